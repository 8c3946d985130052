//! The files a run leaves for other tools: TensorBoard event files read back by the real
//! Python `tensorboard` package agree with `metrics.csv`.

mod common;

use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, PRAXIS};

const PYTHON_CHECK: &str = r#"
import csv, glob, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
run_dir = sys.argv[1]
files = glob.glob(run_dir + "/events.out.tfevents.*")
assert len(files) == 1, files
acc = EventAccumulator(run_dir)
acc.Reload()
rows = list(csv.DictReader(open(run_dir + "/metrics.csv")))
tags = acc.Tags()["scalars"]
checked = 0
for tag in ["charts/success_rate", "charts/episodic_return", "losses/approx_kl", "losses/value_loss", "wire/rejected_stale"]:
    assert tag in tags, (tag, tags)
    events = acc.Scalars(tag)
    assert len(events) == len(rows), (tag, len(events), len(rows))
    for event, row in zip(events, rows):
        assert event.step == int(row["total_env_steps"]), (tag, event.step, row["total_env_steps"])
        expected = float(row[tag])
        assert abs(event.value - expected) <= 1e-6 * max(1.0, abs(expected)), (tag, event.value, expected)
        checked += 1
print("tensorboard ok", checked)
"#;

#[test]
fn tensorboard_reads_the_same_scalars_as_metrics_csv() {
    let run_dir = std::env::temp_dir().join(format!("praxis-tb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    let train = Command::new(PRAXIS)
        .args(["train", "--task", "reach", "--actors", "1", "--epochs", "3", "--steps-per-epoch", "1024", "--run-dir"])
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(train.status.success(), "{}", String::from_utf8_lossy(&train.stderr));
    let output = Command::new("python3").args(["-c", PYTHON_CHECK]).arg(&run_dir).output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success() && text.contains("tensorboard ok 15"), "TensorBoard disagrees with metrics.csv: {text}");
    let _ = std::fs::remove_dir_all(&run_dir);
}
