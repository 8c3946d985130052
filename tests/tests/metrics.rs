//! The files a run leaves for other tools: TensorBoard event files read back by the real
//! Python `tensorboard` package agree with `metrics.csv`, and hold the α and RND-error
//! histograms and rendered episodes.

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

const PYTHON_HISTOGRAMS_AND_IMAGES: &str = r#"
import csv, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
run_dir = sys.argv[1]
acc = EventAccumulator(run_dir, size_guidance={"histograms": 0, "images": 0, "scalars": 0})
acc.Reload()
tags = acc.Tags()
rows = list(csv.DictReader(open(run_dir + "/metrics.csv")))
for tag in ["alpha", "rnd/error"]:
    assert tag in tags["histograms"], (tag, tags)
    events = acc.Histograms(tag)
    assert len(events) == len(rows), (tag, len(events), len(rows))
    for event, row in zip(events, rows):
        h = event.histogram_value
        assert event.step == int(row["total_env_steps"]), (event.step, row["total_env_steps"])
        assert h.num == sum(h.bucket) and h.num > 0, (h.num, sum(h.bucket))
        if tag == "alpha":
            # The mean of the histogram's values is metrics.csv's alpha/mean.
            assert abs(h.sum / h.num - float(row["alpha/mean"])) < 1e-5, (h.sum / h.num, row["alpha/mean"])
assert "render/episode" in tags["images"], tags
images = acc.Images("render/episode")
assert [i.step for i in images] == [int(rows[1]["total_env_steps"]), int(rows[3]["total_env_steps"])], [i.step for i in images]
import struct
png = images[0].encoded_image_string
assert png[:8] == b"\x89PNG\r\n\x1a\n", png[:8]
width, height = struct.unpack(">II", png[16:24])
assert (width, height) == (images[0].width, images[0].height) and width == 8 * 202, (width, height)
print("tensorboard histograms and images ok", len(images))
"#;

/// A skill-based run's α and RND error per step land in TensorBoard as histograms, and with
/// `tensorboard_images = 2` a rendered episode every second epoch as an image; Python's
/// `tensorboard` reads both.
#[test]
fn tensorboard_reads_the_alpha_and_rnd_histograms_and_the_rendered_episodes() {
    let run_dir = std::env::temp_dir().join(format!("praxis-tb-images-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    let skills = common::block_skills();
    let train = Command::new(PRAXIS)
        .args(["train", "--task", "slippery_push", "--algo", "dsr", "--actors", "1", "--epochs", "4", "--steps-per-epoch", "1024"])
        .args(["--set", "tensorboard_images=2", "--skills"])
        .arg(skills)
        .arg("--run-dir")
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(train.status.success(), "{}", String::from_utf8_lossy(&train.stderr));
    let output = Command::new("python3").args(["-c", PYTHON_HISTOGRAMS_AND_IMAGES]).arg(&run_dir).output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success() && text.contains("tensorboard histograms and images ok 2"), "{text}");
    let _ = std::fs::remove_dir_all(&run_dir);
}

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
