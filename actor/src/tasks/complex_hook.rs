//! complex_hook (docs/tasks.md): pull an object out of reach to a goal with a hook. Downstream
//! and paper (the same change): objects of unseen shapes and rigid obstacles scattered over
//! the sweep area.

use rapier3d::prelude::*;

use super::{CUBE_HALF, ManipulationEnv, Params, Scene, Task, Variant};
use crate::robot::{GraspRegion, Graspable};

/// The hook: a handle along x and a tip bar at its +x end reaching toward +y.
pub const HOOK_HANDLE_HALF: Vector = Vector::new(0.15, 0.01, 0.02);
pub const HOOK_TIP_HALF: Vector = Vector::new(0.01, 0.05, 0.02);
/// Centre of the tip bar in the hook's frame.
pub const HOOK_TIP_CENTRE: Vector = Vector::new(0.16, 0.04, 0.0);

pub(super) const SCENE: Scene = Scene { task: Task::ComplexHook, params, build, success };

/// The hook's long lever needs finer contact resolution for a clean sweep.
fn params(base: Params, _variant: Variant) -> Params {
    Params { max_steps: 100, substeps: 4, ..base }
}

fn build(env: &mut ManipulationEnv, world: &mut PhysicsWorld, graspables: &mut Vec<Graspable>, _home: Vector) {
    let p = env.params;
    let shape = match env.variant {
        Variant::Source => ObjectShape::Cube,
        Variant::Downstream | Variant::Paper => ObjectShape::UNSEEN[(env.rng.next_u64() % 4) as usize],
    };
    env.object_shape = shape;
    let object = Vector::new(env.uniform(0.33, 0.40), env.uniform(-0.08, 0.08), 0.0);
    let goal = Vector::new(env.uniform(0.12, 0.18), object.y + env.uniform(-0.015, 0.015), 0.0);
    let hook_at = Vector::new(env.uniform(-0.05, 0.02), env.uniform(-0.2, -0.15), HOOK_HANDLE_HALF.z);
    let body = RigidBodyBuilder::dynamic().translation(object + Vector::Z * shape.rest_z()).rotation(shape.rotation()).can_sleep(false);
    env.object = world.insert(body, shape.collider().friction(p.object_friction).density(p.object_density)).0;
    env.goal = goal + Vector::Z * shape.rest_z();
    let hook = world.insert(
        RigidBodyBuilder::dynamic().translation(hook_at).can_sleep(false),
        ColliderBuilder::compound(vec![
            (Pose::IDENTITY, SharedShape::cuboid(HOOK_HANDLE_HALF.x, HOOK_HANDLE_HALF.y, HOOK_HANDLE_HALF.z)),
            (Pose::from_translation(HOOK_TIP_CENTRE), SharedShape::cuboid(HOOK_TIP_HALF.x, HOOK_TIP_HALF.y, HOOK_TIP_HALF.z)),
        ])
        .friction(1.0)
        .density(500.0),
    );
    env.hook = Some(hook.0);
    graspables.push(Graspable {
        body: hook.0,
        region: GraspRegion { centre: Vector::new(-0.05, 0.0, 0.0), half: Vector::new(0.09, 0.01, 0.015) },
        grip_half: HOOK_HANDLE_HALF,
    });
    if env.variant.shifted() {
        // Rigid obstacles scattered over the sweep area, off the straight pull line.
        for _ in 0..3 {
            let side = if env.rng.next_u64().is_multiple_of(2) { 1.0 } else { -1.0 };
            let at = Vector::new(env.uniform(0.05, 0.35), object.y + side * env.uniform(0.055, 0.12), 0.015);
            world.insert(RigidBodyBuilder::fixed().translation(at), ColliderBuilder::cuboid(0.015, 0.015, 0.015));
        }
    }
}

fn success(env: &ManipulationEnv) -> bool {
    (env.object_position().truncate() - env.goal.truncate()).length() < 0.05
}

/// Shapes of the hook task's object: the source task's cube, and the unseen library of
/// the downstream variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectShape {
    Cube,
    Cylinder,
    TallBox,
    Ball,
    WideBox,
}

impl ObjectShape {
    const UNSEEN: [ObjectShape; 4] = [Self::Cylinder, Self::TallBox, Self::Ball, Self::WideBox];

    fn collider(self) -> ColliderBuilder {
        match self {
            Self::Cube => ColliderBuilder::cuboid(CUBE_HALF, CUBE_HALF, CUBE_HALF),
            // rapier's cylinder axis is y; the body is rotated to stand it on the table.
            Self::Cylinder => ColliderBuilder::cylinder(0.025, 0.03),
            Self::TallBox => ColliderBuilder::cuboid(0.02, 0.02, 0.04),
            Self::Ball => ColliderBuilder::ball(0.03),
            Self::WideBox => ColliderBuilder::cuboid(0.02, 0.045, 0.02),
        }
    }

    /// Height of the centre above the table when resting.
    fn rest_z(self) -> f32 {
        match self {
            Self::Cube => CUBE_HALF,
            Self::Cylinder => 0.025,
            Self::TallBox => 0.04,
            Self::Ball => 0.03,
            Self::WideBox => 0.02,
        }
    }

    fn rotation(self) -> Vector {
        if self == Self::Cylinder { Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0) } else { Vector::ZERO }
    }
}
