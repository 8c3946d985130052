//! `praxis demos` end to end: worker processes, the cache, corruption, and the files read
//! back by the real Python `safetensors` and `numpy` packages.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, PRAXIS};

fn demos(cache: &Path, dataset: &str, episodes: u32, workers: u32) -> String {
    let output = Command::new(PRAXIS)
        .args(["demos", "--dataset", dataset, "--episodes", &episodes.to_string(), "--workers", &workers.to_string(), "--cache-dir"])
        .arg(cache)
        .output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "praxis demos failed: {text}");
    text
}

fn dataset_file(cache: &Path) -> PathBuf {
    let dir = std::fs::read_dir(cache.join("datasets")).unwrap().next().unwrap().unwrap().path();
    dir.join("demos.safetensors")
}

const PYTHON_CHECK: &str = r#"
import json, sys
import numpy as np
from safetensors.numpy import load_file
path, obs_dim, episodes, tasks = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), set(json.loads(sys.argv[4]))
t = load_file(path)
steps = t["obs"].shape[0]
assert t["obs"].dtype == np.float32 and t["obs"].shape == (steps, obs_dim), t["obs"].shape
assert t["actions"].dtype == np.float32 and t["actions"].shape == (steps, 4), t["actions"].shape
ends = t["episode_ends"]
assert ends.dtype == np.int64 and ends.shape == (episodes,), ends.shape
assert np.all(np.diff(ends) > 0) and ends[0] > 0 and ends[-1] == steps, ends
assert t["task_id"].shape == (episodes,) and set(t["task_id"].tolist()) == tasks, t["task_id"]
assert t["success"].dtype == np.uint8 and t["seed"].dtype == np.uint64
assert np.all(np.abs(t["actions"]) <= 1.0)
# Each episode starts from a reset: the gripper starts near its home height.
starts = np.concatenate([[0], ends[:-1]])
assert np.all(np.abs(t["obs"][starts, 2] - 0.12) < 1e-4), t["obs"][starts, 2]
print("python ok", steps)
"#;

fn python_check(path: &Path, obs_dim: usize, episodes: u32, tasks: &str) {
    let output = Command::new("python3")
        .args(["-c", PYTHON_CHECK])
        .arg(path)
        .args([obs_dim.to_string(), episodes.to_string(), tasks.to_string()])
        .output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success() && text.contains("python ok"), "the Python reader disagrees: {text}");
}

#[test]
fn block_and_hook_datasets_are_generated_cached_and_read_by_python() {
    let root = std::env::temp_dir().join(format!("praxis-demos-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);

    let block = root.join("block");
    let first = demos(&block, "block", 30, 2);
    assert!(first.contains("wrote"), "{first}");
    let file = dataset_file(&block);
    let manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(file.with_file_name("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["episodes"], 30);
    assert_eq!(manifest["per_task"]["slippery_push"]["episodes"], 10);
    assert!(manifest["success_rate"].as_f64().unwrap() > 0.7, "{manifest}");
    python_check(&file, 25, 30, "[1, 2, 3]");

    // The same request again is served from the cache: reported as such, and the file is
    // neither regenerated nor rewritten (same inode, same modification time, same bytes).
    use std::os::unix::fs::MetadataExt;
    let before = std::fs::metadata(&file).unwrap();
    let original = std::fs::read(&file).unwrap();
    let again = demos(&block, "block", 30, 2);
    assert!(again.contains("cached") && !again.contains("wrote"), "{again}");
    let after = std::fs::metadata(&file).unwrap();
    assert_eq!((after.ino(), after.modified().unwrap()), (before.ino(), before.modified().unwrap()), "the cached file was rewritten");
    assert_eq!(std::fs::read(&file).unwrap(), original);

    // The dataset does not depend on how many workers made it.
    let single = root.join("single");
    demos(&single, "block", 30, 1);
    assert_eq!(std::fs::read(dataset_file(&single)).unwrap(), std::fs::read(&file).unwrap());

    // A truncated cache entry is reported and regenerated; the reader refuses it meanwhile.
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let error = praxis_actor::demos::DemoFile::load(&file).unwrap_err().to_string();
    assert!(error.contains("demos.safetensors"), "{error}");
    let again = demos(&block, "block", 30, 2);
    assert!(again.contains("corrupt or truncated") && again.contains("wrote"), "{again}");
    assert_eq!(std::fs::read(&file).unwrap(), bytes);

    let hook = root.join("hook");
    demos(&hook, "hook", 6, 2);
    python_check(&dataset_file(&hook), 43, 6, "[4]");
    let _ = std::fs::remove_dir_all(&root);
}

/// Where no bar is drawn (output to a pipe, as in a log or CI), the demonstrations and
/// every phase of pretraining print a line each: nothing runs for minutes unannounced.
#[test]
fn demonstrations_and_pretraining_print_a_line_per_phase_without_a_terminal() {
    let cache = std::env::temp_dir().join(format!("praxis-progress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let output = Command::new(PRAXIS)
        .args(["pretrain", "--dataset", "block", "--episodes", "30", "--workers", "2", "--steps", "30", "--bc-steps", "30"])
        .args(["--dagger-rounds", "1", "--skill-dagger-rounds", "1", "--cache-dir"])
        .arg(&cache)
        .output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "praxis pretrain failed: {text}");
    let lines: Vec<&str> = text.lines().collect();
    for phase in [
        "demos [",
        "block episodes on 2 workers: 0/30",
        "pretrain [",
        "] skills: 1/30",
        "] skills DAgger round 1: the expert labels slippery_push",
        "] skills DAgger: ",
        "] skills as the policy: evaluation episodes",
        "] bc slippery_push: 1/",
        "] bc slippery_push: DAgger round 1, the expert labels",
    ] {
        assert!(lines.iter().any(|l| l.contains(phase)), "no line with {phase:?}:\n{text}");
    }
    let _ = std::fs::remove_dir_all(&cache);
}
