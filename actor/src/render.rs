//! Rendering a task for people: top (x–y) and side (x–z) orthographic views of every
//! body, as a PNG strip of frames: a tiny software rasteriser (convex hulls of each
//! shape's points, filled), encoded by the `png` crate.

use rapier3d::parry::shape::Shape;
use rapier3d::prelude::*;

use crate::locomotion::gather::GatherEnv;
use crate::tasks::ManipulationEnv;
pub use crate::tasks::Role;

impl Role {
    fn colour(self) -> [u8; 3] {
        match self {
            Self::Table => [214, 204, 186],
            Self::Gripper => [70, 70, 80],
            Self::Object => [200, 50, 40],
            Self::Other => [60, 90, 190],
            Self::Fixture => [60, 140, 70],
        }
    }
}

/// World-space points outlining one collider (corners of boxes, rings of round shapes).
fn shape_points(shape: &dyn Shape, pose: &Pose, out: &mut Vec<Vec<Vector>>) {
    if let Some(compound) = shape.as_compound() {
        for (part_pose, part) in compound.shapes() {
            shape_points(part.as_ref(), &(*pose * *part_pose), out);
        }
        return;
    }
    let mut points = Vec::new();
    if let Some(cuboid) = shape.as_cuboid() {
        let h = cuboid.half_extents;
        for corner in 0..8 {
            let sign = |bit: u32| if corner & (1 << bit) == 0 { -1.0 } else { 1.0 };
            points.push(pose.transform_point(Vector::new(sign(0) * h.x, sign(1) * h.y, sign(2) * h.z)));
        }
    } else if let Some(ball) = shape.as_ball() {
        for i in 0..24 {
            let a = i as f32 * std::f32::consts::TAU / 24.0;
            for (u, v) in [(Vector::X, Vector::Y), (Vector::X, Vector::Z)] {
                points.push(pose.translation + (u * a.cos() + v * a.sin()) * ball.radius);
            }
        }
    } else if let Some(cylinder) = shape.as_cylinder() {
        for i in 0..24 {
            let a = i as f32 * std::f32::consts::TAU / 24.0;
            for y in [-cylinder.half_height, cylinder.half_height] {
                points.push(pose.transform_point(Vector::new(a.cos() * cylinder.radius, y, a.sin() * cylinder.radius)));
            }
        }
    } else {
        let aabb = shape.compute_aabb(pose);
        for corner in 0..8 {
            let pick = |bit: u32, lo: f32, hi: f32| if corner & (1 << bit) == 0 { lo } else { hi };
            points.push(Vector::new(
                pick(0, aabb.mins.x, aabb.maxs.x),
                pick(1, aabb.mins.y, aabb.maxs.y),
                pick(2, aabb.mins.z, aabb.maxs.z),
            ));
        }
    }
    out.push(points);
}

/// An RGB image.
#[derive(Debug, Clone)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

impl Image {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Self {
        Self { width, height, pixels: background.iter().copied().cycle().take(width * height * 3).collect() }
    }

    fn set(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.pixels[i..i + 3].copy_from_slice(&colour);
        }
    }

    /// Fills the convex hull of `points` (pixel coordinates).
    fn fill_hull(&mut self, points: &[(f32, f32)], colour: [u8; 3]) {
        let hull = convex_hull(points);
        if hull.len() < 3 {
            return;
        }
        let (min_x, max_x) = hull.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
        let (min_y, max_y) = hull.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
        for y in min_y.floor() as i64..=max_y.ceil() as i64 {
            for x in min_x.floor() as i64..=max_x.ceil() as i64 {
                let p = (x as f32 + 0.5, y as f32 + 0.5);
                let inside = (0..hull.len()).all(|i| {
                    let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
                    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0) >= 0.0
                });
                if inside {
                    self.set(x, y, colour);
                }
            }
        }
    }

    /// Copies `other` into this image at (`x`, `y`).
    pub fn blit(&mut self, other: &Image, x: usize, y: usize) {
        for row in 0..other.height {
            for col in 0..other.width {
                let i = (row * other.width + col) * 3;
                self.set((x + col) as i64, (y + row) as i64, [other.pixels[i], other.pixels[i + 1], other.pixels[i + 2]]);
            }
        }
    }

    /// The image as a PNG file (8-bit RGB, deflate-compressed by the `png` crate).
    pub fn to_png(&self) -> Vec<u8> {
        let mut png = Vec::new();
        let mut encoder = png::Encoder::new(&mut png, self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Balanced);
        let mut writer = encoder.write_header().expect("a PNG header should encode into memory");
        writer.write_image_data(&self.pixels).expect("the pixels should match the image size");
        writer.finish().expect("a PNG should finish into memory");
        png
    }
}

/// Andrew's monotone chain, counter-clockwise.
fn convex_hull(points: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let mut points = points.to_vec();
    points.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f32, f32), a: (f32, f32), b: (f32, f32)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f32, f32)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f32, f32)>> = if pass == 0 { Box::new(points.iter()) } else { Box::new(points.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Pixels per metre and the world window of each view.
const VIEW_PX: usize = 200;
const WINDOW: (f32, f32) = (-0.3, 0.5);
const SIDE_Z: (f32, f32) = (-0.05, 0.35);

/// One frame: the top view above the side view.
pub fn frame(env: &ManipulationEnv) -> Image {
    let world = env.world();
    let roles = env.roles();
    let scale = VIEW_PX as f32 / (WINDOW.1 - WINDOW.0);
    let mut shapes: Vec<(Role, Vec<Vector>)> = Vec::new();
    for (_, collider) in world.colliders.iter() {
        let role = collider.parent().map_or(Role::Fixture, &roles);
        let mut parts = Vec::new();
        shape_points(collider.shape(), collider.position(), &mut parts);
        shapes.extend(parts.into_iter().map(|p| (role, p)));
    }
    let mut top = Image::new(VIEW_PX, VIEW_PX, [245, 245, 245]);
    let mut side = Image::new(VIEW_PX, VIEW_PX / 2, [245, 245, 245]);
    // Top view: lowest first, so what is on top stays visible.
    shapes.sort_by(|a, b| {
        let za = a.1.iter().map(|p| p.z).fold(f32::MIN, f32::max);
        let zb = b.1.iter().map(|p| p.z).fold(f32::MIN, f32::max);
        za.partial_cmp(&zb).unwrap_or(std::cmp::Ordering::Equal)
    });
    for (role, points) in &shapes {
        let projected: Vec<(f32, f32)> = points.iter().map(|p| ((p.x - WINDOW.0) * scale, (WINDOW.1 - p.y) * scale)).collect();
        top.fill_hull(&projected, role.colour());
    }
    // Side view (looking along +y): farthest first.
    shapes.sort_by(|a, b| {
        let ya = a.1.iter().map(|p| p.y).fold(f32::MIN, f32::max);
        let yb = b.1.iter().map(|p| p.y).fold(f32::MIN, f32::max);
        yb.partial_cmp(&ya).unwrap_or(std::cmp::Ordering::Equal)
    });
    let side_scale = (VIEW_PX / 2) as f32 / (SIDE_Z.1 - SIDE_Z.0);
    for (role, points) in &shapes {
        let projected: Vec<(f32, f32)> = points.iter().map(|p| ((p.x - WINDOW.0) * scale, (SIDE_Z.1 - p.z) * side_scale)).collect();
        side.fill_hull(&projected, role.colour());
    }
    // The goal as a cross in both views.
    let goal = env.state().goal;
    for d in -4i64..=4 {
        let (gx, gy) = (((goal.x - WINDOW.0) * scale) as i64, ((WINDOW.1 - goal.y) * scale) as i64);
        top.set(gx + d, gy + d, [0, 160, 0]);
        top.set(gx + d, gy - d, [0, 160, 0]);
        let gz = ((SIDE_Z.1 - goal.z) * side_scale) as i64;
        side.set(gx + d, gz + d, [0, 160, 0]);
        side.set(gx + d, gz - d, [0, 160, 0]);
    }
    let mut image = Image::new(VIEW_PX, VIEW_PX + VIEW_PX / 2 + 2, [40, 40, 40]);
    image.blit(&top, 0, 0);
    image.blit(&side, 0, VIEW_PX + 2);
    image
}

/// Pixels of a Gather frame's side.
const GATHER_PX: usize = 240;

/// An env Praxis's renderer draws: a manipulation task's or a Gather task's.
pub trait Drawn: crate::env::Env {
    /// The env as it is now.
    fn frame(&self) -> Image;
    /// Simulated seconds per env step (the frame rate of one frame a step).
    fn step_s(&self) -> f32;
}

impl Drawn for ManipulationEnv {
    fn frame(&self) -> Image {
        frame(self)
    }

    fn step_s(&self) -> f32 {
        self.params.step_s
    }
}

impl<R: crate::locomotion::Robot> Drawn for GatherEnv<R> {
    fn frame(&self) -> Image {
        gather_frame(self)
    }

    fn step_s(&self) -> f32 {
        self.physics().step_s
    }
}

/// The env of `task` as [`crate::tasks::make_env_with`] builds it, where the renderer
/// draws it; `Ok(None)` for reach (kinematic) and for an env with repeated actions.
pub fn drawn_env(
    task: praxis_proto::config::Task,
    variant: praxis_proto::config::Variant,
    env: &praxis_proto::config::EnvConfig,
    seed: u64,
) -> Result<Option<Box<dyn Drawn>>, String> {
    use crate::locomotion::{Robot, RobotVisitor, gather_env, with_robot};
    struct Make<'a>(praxis_proto::config::Task, &'a praxis_proto::config::EnvConfig, u64);
    impl RobotVisitor for Make<'_> {
        type Out = Option<Box<dyn Drawn>>;
        fn visit<R: Robot>(self) -> Self::Out {
            gather_env::<R>(self.0, self.1, self.2).map(|env| Box::new(env) as Box<dyn Drawn>)
        }
    }
    if env.repeat() > 1 {
        return Ok(None);
    }
    if crate::tasks::is_manipulation(task) {
        return Ok(Some(Box::new(ManipulationEnv::with_env(task, variant, env, seed)?)));
    }
    Ok(with_robot(task, Make(task, env, seed)).flatten())
}

/// One top-down frame of Gather: the arena's grid, apples (green) and bombs (red) as discs
/// of the catch radius's outline, and the robot's bodies as capsules from above, its head or
/// torso darker.
pub fn gather_frame<R: crate::locomotion::Robot>(env: &GatherEnv<R>) -> Image {
    let params = env.params();
    // The grid spans [−A, A − 2]; a margin of 2 either side.
    let (low, high) = (-params.activity_range - 2.0, params.activity_range + 2.0);
    let scale = GATHER_PX as f64 / (high - low);
    let px = |x: f64, y: f64| ((x - low) * scale, (high - y) * scale);
    let mut image = Image::new(GATHER_PX, GATHER_PX, [245, 245, 245]);
    for (cx, cy) in params.cells() {
        let (x, y) = px(cx as f64, cy as f64);
        image.set(x as i64, y as i64, [180, 180, 180]);
    }
    let disc = |image: &mut Image, x: f64, y: f64, radius: f64, colour: [u8; 3]| {
        let ring: Vec<(f32, f32)> = (0..16)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                let (u, v) = px(x + radius * a.cos(), y + radius * a.sin());
                (u as f32, v as f32)
            })
            .collect();
        image.fill_hull(&ring, colour);
    };
    for o in env.objects() {
        disc(&mut image, o.x, o.y, 0.3, if o.apple { [40, 170, 60] } else { [200, 50, 40] });
    }
    for (k, (a, b, r)) in env.robot().top_view().into_iter().enumerate() {
        let colour = if k == 0 { [30, 30, 40] } else { [90, 90, 110] };
        let mut outline = Vec::new();
        for end in [a, b] {
            for step in 0..8 {
                let t = step as f64 * std::f64::consts::TAU / 8.0;
                let (u, v) = px(end[0] + r * t.cos(), end[1] + r * t.sin());
                outline.push((u as f32, v as f32));
            }
        }
        image.fill_hull(&outline, colour);
    }
    image
}

/// Frames as an animated GIF (looping, `delay_cs` hundredths of a second per frame). The
/// renderer paints with a handful of flat colours, so one exact global palette holds them
/// all; frames of another size than the first are refused.
pub fn gif(frames: &[Image], delay_cs: u16) -> Result<Vec<u8>, String> {
    let first = frames.first().ok_or("no frames to animate")?;
    let (width, height) = (first.width, first.height);
    if width > usize::from(u16::MAX) || height > usize::from(u16::MAX) {
        return Err(format!("{width}×{height}: larger than a GIF frame can be"));
    }
    let mut palette: Vec<[u8; 3]> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut indexed = Vec::with_capacity(frames.len());
    for (n, frame) in frames.iter().enumerate() {
        if (frame.width, frame.height) != (width, height) {
            return Err(format!("frame {n} is {}×{}, the first {width}×{height}", frame.width, frame.height));
        }
        let mut pixels = Vec::with_capacity(width * height);
        for rgb in frame.pixels.chunks_exact(3) {
            let colour = [rgb[0], rgb[1], rgb[2]];
            let i = match index.get(&colour) {
                Some(&i) => i,
                None => {
                    if palette.len() == 256 {
                        return Err("more than 256 colours: not a frame of this renderer".into());
                    }
                    palette.push(colour);
                    index.insert(colour, (palette.len() - 1) as u8);
                    (palette.len() - 1) as u8
                }
            };
            pixels.push(i);
        }
        indexed.push(pixels);
    }
    // A GIF palette has a power-of-two size of at least 2.
    let size = palette.len().next_power_of_two().max(2);
    palette.resize(size, [0, 0, 0]);
    let flat: Vec<u8> = palette.iter().flatten().copied().collect();
    let mut out = Vec::new();
    {
        let mut encoder = gif::Encoder::new(&mut out, width as u16, height as u16, &flat).map_err(|e| e.to_string())?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(|e| e.to_string())?;
        for pixels in indexed {
            let frame =
                gif::Frame { width: width as u16, height: height as u16, delay: delay_cs, buffer: pixels.into(), ..Default::default() };
            encoder.write_frame(&frame).map_err(|e| e.to_string())?;
        }
    }
    Ok(out)
}

/// Frames side by side, separated by a thin dark line.
pub fn strip(frames: &[Image]) -> Image {
    let (w, h) = frames.first().map_or((1, 1), |f| (f.width, f.height));
    let mut image = Image::new(frames.len().max(1) * (w + 2), h, [40, 40, 40]);
    for (i, frame) in frames.iter().enumerate() {
        image.blit(frame, i * (w + 2), 0);
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::{Task, Variant};

    #[test]
    fn an_image_round_trips_through_a_png_decoder_and_compresses() {
        let mut image = Image::new(300, 200, [1, 2, 3]);
        image.fill_hull(&[(10.0, 10.0), (120.0, 15.0), (60.0, 150.0)], [200, 50, 40]);
        let png = image.to_png();
        let mut reader = png::Decoder::new(std::io::Cursor::new(&png)).read_info().unwrap();
        let mut pixels = vec![0; 300 * 200 * 3];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height, info.color_type), (300, 200, png::ColorType::Rgb));
        assert_eq!(pixels, image.pixels, "every pixel as drawn");
        assert!(png.len() < pixels.len() / 20, "a flat image compresses: {} bytes", png.len());
    }

    #[test]
    fn a_frame_shows_the_object_and_the_gripper() {
        let env = ManipulationEnv::new(Task::PyramidStack, Variant::Source, 1).unwrap();
        let image = frame(&env);
        let count = |colour: [u8; 3]| image.pixels.chunks(3).filter(|p| *p == colour).count();
        assert!(count(Role::Object.colour()) > 20, "the small cube is drawn");
        assert!(count(Role::Other.colour()) > 20, "the big cube is drawn");
        assert!(count(Role::Gripper.colour()) > 10, "the gripper is drawn");
        assert!(count(Role::Table.colour()) > 1000, "the table is drawn");
    }
}
