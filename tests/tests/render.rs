//! `praxis render` of a scripted episode and of a checkpoint trained through the runtime.

mod common;

use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, PRAXIS};

/// Role colours of `praxis_actor::render` (table, gripper, object) and the goal cross.
const TABLE: [u8; 3] = [214, 204, 186];
const GRIPPER: [u8; 3] = [70, 70, 80];
const OBJECT: [u8; 3] = [200, 50, 40];
const GOAL: [u8; 3] = [0, 160, 0];
/// One frame of the strip: 200 px wide, then a 2 px separator.
const FRAME_W: usize = 202;

/// Decodes a strip with a real PNG decoder and returns each frame's RGB pixels.
fn frames_of(path: &std::path::Path) -> Vec<Vec<[u8; 3]>> {
    let bytes = std::fs::read(path).unwrap();
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (width, height) = (reader.info().width as usize, reader.info().height as usize);
    let mut pixels = vec![0; width * height * 3];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((info.color_type, info.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
    assert_eq!(width % FRAME_W, 0, "a strip of whole frames: {width}");
    (0..width / FRAME_W)
        .map(|f| {
            let mut frame = Vec::new();
            for y in 0..height {
                for x in f * FRAME_W..f * FRAME_W + 200 {
                    let i = (y * width + x) * 3;
                    frame.push([pixels[i], pixels[i + 1], pixels[i + 2]]);
                }
            }
            frame
        })
        .collect()
}

/// Every frame of the strip at `path` shows the table, the gripper, the object and the
/// goal; returns the frames.
fn assert_scene(path: &std::path::Path, frames: usize) -> Vec<Vec<[u8; 3]>> {
    let decoded = frames_of(path);
    assert_eq!(decoded.len(), frames, "{}", path.display());
    for (index, frame) in decoded.iter().enumerate() {
        let count = |colour: [u8; 3]| frame.iter().filter(|p| **p == colour).count();
        for (what, colour, at_least) in [("table", TABLE, 1000), ("gripper", GRIPPER, 10), ("object", OBJECT, 10), ("goal", GOAL, 5)] {
            assert!(count(colour) >= at_least, "frame {index} of {}: {what} has {} pixels", path.display(), count(colour));
        }
    }
    decoded
}

#[test]
fn episodes_render_from_the_scripted_controller_and_from_a_checkpoint() {
    let root = std::env::temp_dir().join(format!("praxis-render-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let scripted = root.join("scripted.png");
    let output = Command::new(PRAXIS)
        .args(["render", "--task", "pyramid_stack", "--variant", "downstream", "--out"])
        .arg(&scripted)
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let frames = assert_scene(&scripted, 8);
    // The scripted controller moves the scene: the episode's frames are not all alike.
    assert!(frames.windows(2).any(|pair| pair[0] != pair[1]), "every frame of the scripted episode is the same");

    let run_dir = root.join("run");
    let train = Command::new(PRAXIS)
        .args([
            "train",
            "--task",
            "slippery_push",
            "--algo",
            "ppo",
            "--actors",
            "1",
            "--epochs",
            "1",
            "--steps-per-epoch",
            "512",
            "--run-dir",
        ])
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(train.status.success(), "{}", String::from_utf8_lossy(&train.stderr));
    let learned = root.join("learned.png");
    let checkpoint = run_dir.join("checkpoints/epoch-000001");
    let output = Command::new(PRAXIS)
        .args(["render", "--task", "slippery_push", "--policy"])
        .arg(&checkpoint)
        .arg("--out")
        .arg(&learned)
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert_scene(&learned, 8);

    // A checkpoint of another task is refused with a reason.
    let output =
        Command::new(PRAXIS).args(["render", "--task", "complex_hook", "--policy"]).arg(&checkpoint).output_within(COMMAND_TIMEOUT);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("trained on task slippery_push, not complex_hook"));

    // Animations: `render --gif` and `evaluate --video` write GIFs a real decoder reads,
    // one frame per step, every frame the scene, at the task's 25 Hz (4 cs per frame).
    let animated = root.join("learned.gif");
    let output = Command::new(PRAXIS)
        .args(["render", "--task", "slippery_push", "--policy"])
        .arg(&checkpoint)
        .args(["--out"])
        .arg(root.join("again.png"))
        .arg("--gif")
        .arg(&animated)
        .output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let steps: usize = stdout.split(" frames, ").next().unwrap().rsplit('(').next().unwrap().parse().unwrap();
    let strip_steps: usize = stdout.lines().nth(1).unwrap().split(" steps").next().unwrap().rsplit(", ").next().unwrap().parse().unwrap();
    assert_eq!(steps, strip_steps, "one frame per step: {stdout}");
    assert_eq!(gif_frames(&animated).len(), steps);
    let video = root.join("video");
    let output =
        Command::new(PRAXIS).arg("evaluate").arg(&run_dir).args(["--episodes", "2", "--video"]).arg(&video).output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let lengths: usize = (0..2).map(|e| gif_frames(&video.join(format!("episode-{e:03}.gif"))).len()).sum();
    assert_eq!(lengths as f64, 2.0 * json["mean_length"].as_f64().unwrap(), "one frame per step of each episode: {stdout}");
    let _ = std::fs::remove_dir_all(&root);
}

/// Decodes an animated GIF with the `gif` crate's decoder: each frame's RGB pixels, after
/// checking every frame shows the scene and lasts 4 cs.
fn gif_frames(path: &std::path::Path) -> Vec<Vec<[u8; 3]>> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(file).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut frames = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.width, frame.height, frame.delay), (200, 302, 4), "{}", path.display());
        let pixels: Vec<[u8; 3]> = frame.buffer.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
        for (what, colour) in [("table", TABLE), ("gripper", GRIPPER), ("object", OBJECT), ("goal", GOAL)] {
            assert!(pixels.contains(&colour), "frame {} of {}: no {what}", frames.len(), path.display());
        }
        frames.push(pixels);
    }
    assert!(!frames.is_empty(), "{}", path.display());
    frames
}

/// The Gather tasks render from above: apples, bombs and the robot in every GIF frame, a
/// frame every 10 steps lasting their time (0.5 s for the snake, 0.1 s for the ant), and
/// the strip as a PNG.
#[test]
fn the_gather_tasks_render_their_arena_from_above() {
    const APPLE: [u8; 3] = [40, 170, 60];
    const BOMB: [u8; 3] = [200, 50, 40];
    const HEAD: [u8; 3] = [30, 30, 40];
    let root = std::env::temp_dir().join(format!("praxis-render-gather-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    for (task, delay) in [("snake_gather", 50), ("ant_gather", 10)] {
        let (strip, animated) = (root.join(format!("{task}.png")), root.join(format!("{task}.gif")));
        let output = Command::new(PRAXIS)
            .args(["render", "--task", task, "--set", "env.max_steps=40", "--out"])
            .arg(&strip)
            .arg("--gif")
            .arg(&animated)
            .output_within(COMMAND_TIMEOUT);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(output.status.success(), "{task}: {}", String::from_utf8_lossy(&output.stderr));
        assert!(stdout.contains("(4 frames, one every 10 steps)") && stdout.contains("40 steps"), "{task}: {stdout}");
        let file = std::fs::File::open(&animated).unwrap();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(file).unwrap();
        let mut frames = 0;
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!((frame.width, frame.height, frame.delay), (240, 240, delay), "{task}");
            let pixels: Vec<[u8; 3]> = frame.buffer.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
            for (what, colour) in [("apple", APPLE), ("bomb", BOMB), ("robot's head or torso", HEAD)] {
                assert!(pixels.contains(&colour), "{task} frame {frames}: no {what}");
            }
            frames += 1;
        }
        assert_eq!(frames, 4, "{task}");
        let bytes = std::fs::read(&strip).unwrap();
        let reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        assert_eq!(reader.info().height, 240, "{task}: one row of top-down frames");
    }
    // Gather's keys are refused for a manipulation task, naming the key.
    let output = Command::new(PRAXIS).args(["render", "--task", "slippery_push", "--set", "env.apples=3"]).output_within(COMMAND_TIMEOUT);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("env.apples = "), "{}", String::from_utf8_lossy(&output.stderr));
    let _ = std::fs::remove_dir_all(&root);
}
