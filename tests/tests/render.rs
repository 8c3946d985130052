//! `praxis render` of a scripted episode and of a checkpoint trained through the runtime.

mod common;

use std::process::Command;

use common::PRAXIS;

fn assert_png(path: &std::path::Path) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    assert!(width > 400, "a strip of frames is wide: {width}");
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
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert_png(&scripted);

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
        .output()
        .unwrap();
    assert!(train.status.success(), "{}", String::from_utf8_lossy(&train.stderr));
    let learned = root.join("learned.png");
    let checkpoint = run_dir.join("checkpoints/epoch-000001");
    let output = Command::new(PRAXIS)
        .args(["render", "--task", "slippery_push", "--policy"])
        .arg(&checkpoint)
        .arg("--out")
        .arg(&learned)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert_png(&learned);

    // A checkpoint of another task is refused with a reason.
    let output = Command::new(PRAXIS).args(["render", "--task", "complex_hook", "--policy"]).arg(&checkpoint).output().unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("trained on task \"slippery_push\""));
    let _ = std::fs::remove_dir_all(&root);
}
