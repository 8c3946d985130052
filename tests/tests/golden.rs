//! Golden determinism: three short fixed-seed runs through the real runtime (`praxis
//! train`: an in-process coordinator, a learner and two actor processes over iceoryx2)
//! reproduce their recorded metrics bit for bit — every column of metrics.csv except the
//! wall-clock ones. A change that should not change numbers keeps these files as they
//! are; a change that deliberately does re-blesses them with
//!
//! ```text
//! PRAXIS_BLESS=1 cargo test -p praxis-tests --test golden
//! ```
//!
//! and says why in its commit message.
//!
//! Bit for bit holds on one kind of machine: the matrix products' kernels and blocking
//! (the `gemm` crate under burn-flex) follow the CPU's instruction set and cache sizes, so
//! an AVX2 machine and an AVX-512 one round differently from the first product on. Each
//! CPU model therefore has its own fixtures, `fixtures/golden/<model>/` (the model name of
//! /proc/cpuinfo as a slug); on a model without them the tests fail and say how to record
//! them. Re-bless on every model that has fixtures when a change moves the numbers.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, PRAXIS};
use praxis_coordinator::cleanup::processes_naming;

/// The skills of the main job (`praxis pretrain`'s defaults), made once and cached by
/// content under the target folder, shared with the skills tests; once per test binary.
fn skills() -> PathBuf {
    static SKILLS: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SKILLS.get_or_init(make_skills).clone()
}

fn make_skills() -> PathBuf {
    let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("praxis-cache");
    let output = Command::new(PRAXIS).args(["pretrain", "--dataset", "block", "--cache-dir"]).arg(&cache).output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "pretrain failed: {stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let line = stdout.lines().find(|l| l.starts_with("skills: ") || l.starts_with("cached skills: ")).expect("pretrain names its file");
    PathBuf::from(line.split_once("skills: ").unwrap().1.split(" (").next().unwrap())
}

/// Columns that measure time, not data.
fn is_timing(column: &str) -> bool {
    column.starts_with("time/") || column.starts_with("charts/sps")
}

/// metrics.csv without its timing columns, as text.
fn comparable_metrics(run_dir: &Path) -> String {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    let keep: Vec<usize> = (0..rows[0].len()).filter(|&i| !is_timing(rows[0][i])).collect();
    assert!(keep.len() > 10, "metrics.csv has its data columns: {:?}", rows[0]);
    rows.iter().map(|row| keep.iter().map(|&i| row[i]).collect::<Vec<_>>().join(",") + "\n").collect()
}

/// The fixtures of every CPU model.
fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/golden")
}

/// This machine's CPU model as a folder name: /proc/cpuinfo's first `model name`,
/// lowercased, every run of other characters than letters and digits one `-` (the
/// architecture's name where there is none).
fn cpu_model() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find_map(|line| line.strip_prefix("model name").and_then(|rest| rest.split_once(':')).map(|(_, name)| name.to_string()))
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    slug(&model)
}

fn slug(text: &str) -> String {
    let lowered: String = text.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { ' ' }).collect();
    lowered.split_whitespace().collect::<Vec<_>>().join("-")
}

fn fixture(name: &str) -> PathBuf {
    fixtures().join(cpu_model()).join(format!("{name}.csv"))
}

/// The recorded metrics `name` of this CPU model.
fn recorded(name: &str) -> String {
    let path = fixture(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| {
        let models: Vec<String> = std::fs::read_dir(fixtures())
            .map(|dir| dir.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        panic!(
            "{}: {e}. The fixtures are bit-exact per CPU model and this one ({}) has none (recorded: {models:?}); \
             record them here with PRAXIS_BLESS=1 cargo test -p praxis-tests --test golden, from a commit whose \
             numbers are known good",
            path.display(),
            cpu_model()
        )
    })
}

#[test]
fn cpu_models_become_folder_names() {
    assert_eq!(slug("Intel(R) Xeon(R) Processor"), "intel-r-xeon-r-processor");
    assert_eq!(slug(" AMD EPYC 7B13 64-Core Processor"), "amd-epyc-7b13-64-core-processor");
    assert!(!cpu_model().is_empty());
}

/// Trains `args` into a fresh folder and compares its metrics with the fixture `name`
/// (or writes the fixture, with PRAXIS_BLESS=1).
fn golden(name: &str, args: &[&str]) {
    let run_dir = std::env::temp_dir().join(format!("praxis-golden-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    let output = Command::new(PRAXIS)
        .arg("train")
        .args(args)
        // Two update threads whatever the machine: the data-parallel and concurrent update
        // paths run, and the result does not depend on the cores CI has.
        .args(["--actors", "2", "--learner-threads", "2", "--seed", "1", "--run-dir"])
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "{name}: {}", String::from_utf8_lossy(&output.stderr));
    let got = comparable_metrics(&run_dir);
    let path = fixture(name);
    if std::env::var_os("PRAXIS_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &got).unwrap();
        println!("blessed {}", path.display());
    } else {
        let want = recorded(name);
        if got != want {
            let header: Vec<&str> = want.lines().next().unwrap_or_default().split(',').collect();
            let first_difference = want
                .lines()
                .zip(got.lines())
                .enumerate()
                .find_map(|(row, (w, g))| {
                    w.split(',')
                        .zip(g.split(','))
                        .enumerate()
                        .find(|(_, (a, b))| a != b)
                        .map(|(col, (a, b))| format!("row {row}, column {}: recorded {a}, now {b}", header.get(col).unwrap_or(&"?")))
                })
                .unwrap_or_else(|| "a different number of rows or columns".into());
            panic!("{name}: metrics differ from {} ({first_difference})\nrecorded:\n{want}\nnow:\n{got}", path.display());
        }
    }
    let _ = std::fs::remove_dir_all(&run_dir);
}

#[test]
fn reach_ppo_reproduces_its_recorded_metrics() {
    golden("reach-ppo", &["--task", "reach", "--algo", "ppo", "--epochs", "3", "--steps-per-epoch", "2048"]);
}

/// A 3-epoch skill-based run of `algo` on `task`/`variant` with the main job's skills.
fn golden_skill_run(name: &str, task: &str, variant: &str, algo: &str) {
    let skills = skills();
    let args = ["--task", task, "--variant", variant, "--algo", algo, "--epochs", "3", "--steps-per-epoch", "4096", "--skills"];
    golden(name, &[&args[..], &[skills.to_str().unwrap()]].concat());
}

#[test]
fn downstream_slippery_push_dsr_reproduces_its_recorded_metrics() {
    golden_skill_run("slippery_push-downstream-dsr", "slippery_push", "downstream", "dsr");
}

/// The dsr golden run killed after its first checkpoint (SIGKILL of `praxis train`: its
/// coordinator dies, the learner and the actors get SIGTERM) and continued with `praxis
/// resume`: the resumed actors rebuild their envs' episodes in progress — the skill-based
/// path, whose actors sample skills — and the learner its networks, optimizers, RND and
/// open episodes, so metrics.csv is the uninterrupted run's fixture, bit for bit.
#[test]
fn downstream_slippery_push_dsr_killed_and_resumed_reproduces_its_recorded_metrics() {
    if std::env::var_os("PRAXIS_BLESS").is_some() {
        return; // the uninterrupted run blesses the fixture; this one only compares with it
    }
    let skills = skills();
    let run_dir = std::env::temp_dir().join(format!("praxis-golden-resumed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut train = Command::new(PRAXIS)
        .arg("train")
        .args(["--task", "slippery_push", "--variant", "downstream", "--algo", "dsr", "--epochs", "3", "--steps-per-epoch", "4096"])
        .args(["--skills", skills.to_str().unwrap(), "--actors", "2", "--learner-threads", "2", "--seed", "1", "--run-dir"])
        .arg(&run_dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // A checkpoint's manifest is its last file, renamed into place with it.
    let first = run_dir.join("checkpoints/epoch-000001/manifest.json");
    common::wait_until("the first checkpoint", COMMAND_TIMEOUT, || first.exists());
    train.kill().unwrap();
    common::wait_child(&mut train, "the killed praxis train", std::time::Duration::from_secs(10));
    // The learner finishes what it was writing and exits on its SIGTERM; then nothing of
    // the run may still touch the folder.
    common::wait_until("the run's processes to exit", std::time::Duration::from_secs(60), || processes_naming(&run_dir).is_empty());
    let rows = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap().lines().count() - 1;
    assert!(rows < 3, "the kill came after the last epoch ({rows} rows): nothing was resumed");
    let output = Command::new(PRAXIS).arg("resume").arg(&run_dir).output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "praxis resume: {}", String::from_utf8_lossy(&output.stderr));
    let logs: String =
        ["actor-0", "actor-1"].iter().map(|a| std::fs::read_to_string(run_dir.join(format!("logs/{a}.log"))).unwrap()).collect();
    assert_eq!(logs.matches("restored the envs of the checkpoint").count(), 2, "both actors restored their envs:\n{logs}");
    let want = recorded("slippery_push-downstream-dsr");
    assert_eq!(comparable_metrics(&run_dir), want, "the resumed run's metrics differ from the uninterrupted run's fixture");
    let _ = std::fs::remove_dir_all(&run_dir);
}

#[test]
fn table_cleanup_reskill_reproduces_its_recorded_metrics() {
    golden_skill_run("table_cleanup-source-reskill", "table_cleanup", "source", "reskill");
}
