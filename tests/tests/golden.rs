//! Golden determinism: short fixed-seed runs of every acting shape (flat, skill-based with
//! one and with several resolutions, HiPPO's) through the real runtime (`praxis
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
//! Bit for bit holds between machines that run the same instructions in the same order:
//! the element-wise kernels follow the SIMD level (AVX2 or AVX-512 lanes sum in another
//! order) and the matrix products' blocking follows the cache sizes gemm reads from sysfs.
//! The fixtures are therefore keyed by the machine's numeric identity (`praxis machine`,
//! [`praxis::machine::numeric_identity`]), `fixtures/golden/<identity>/`, not by the CPU's
//! model name. On a machine without fixtures the comparisons are skipped, visibly (stderr
//! and `$PRAXIS_SKIP_LOG`), and what needs no fixture still runs: each run is trained twice
//! and must be identical, and the killed-and-resumed run must equal the uninterrupted one.
//! `PRAXIS_GOLDEN=strict` (set by `.ci/run` where fixtures exist) makes a missing fixture a
//! failure. Re-bless on every identity that has fixtures when a change moves the numbers.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, PRAXIS};
use praxis_coordinator::cleanup::processes_naming;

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

/// The fixtures of every numeric identity.
fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/golden")
}

fn fixture(name: &str) -> PathBuf {
    fixtures().join(praxis::machine::numeric_identity()).join(format!("{name}.csv"))
}

/// The identities that have fixtures.
fn recorded_identities() -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_dir(fixtures())
        .map(|dir| dir.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    ids.sort();
    ids
}

/// The recorded metrics `name` of this machine's identity; `None` where it has none
/// (reported as a skip of `test`), a failure under `PRAXIS_GOLDEN=strict`.
fn recorded(test: &str, name: &str) -> Option<String> {
    let path = fixture(name);
    match std::fs::read_to_string(&path) {
        Ok(text) => Some(text),
        Err(e) => {
            let why = format!(
                "no golden fixture for numeric identity {} ({}: {e}; recorded: {:?}); record them with \
                 PRAXIS_BLESS=1 cargo test -p praxis-tests --test golden, from a commit whose numbers are known good",
                praxis::machine::numeric_identity(),
                path.display(),
                recorded_identities()
            );
            assert!(std::env::var("PRAXIS_GOLDEN").as_deref() != Ok("strict"), "PRAXIS_GOLDEN=strict: {why}");
            common::skipped(&format!("golden::{test} (the comparison with the fixture)"), &why);
            None
        }
    }
}

#[test]
fn every_recorded_identity_has_every_fixture_and_praxis_machine_prints_the_identity() {
    let names = [
        "reach-ppo",
        "slippery_push-downstream-dsr",
        "table_cleanup-source-reskill",
        "table_cleanup-source-multires_dsr",
        "pyramid_stack-source-hippo",
    ];
    for id in recorded_identities() {
        assert!(["x86_64-", "aarch64-"].iter().any(|arch| id.starts_with(arch)) && id.contains("-simd_") && id.contains("-gemm_"), "{id}");
        for name in names {
            let file = fixtures().join(&id).join(format!("{name}.csv"));
            assert!(file.is_file(), "{} is missing", file.display());
        }
    }
    // The variable that stands in for another machine reaches `praxis machine` too.
    let output =
        Command::new(PRAXIS).arg("machine").env(praxis::machine::NUMERIC_IDENTITY_VAR, "x86_64-simd_test").output_within(COMMAND_TIMEOUT);
    assert_eq!(String::from_utf8_lossy(&output.stdout).trim(), "x86_64-simd_test");
    let output = Command::new(PRAXIS).arg("machine").env_remove(praxis::machine::NUMERIC_IDENTITY_VAR).output_within(COMMAND_TIMEOUT);
    assert_eq!(
        String::from_utf8_lossy(&output.stdout).trim(),
        praxis::machine::identity_of_this_machine(),
        "praxis machine prints the identity this test binary computes"
    );
}

/// `praxis train ARGS` into a fresh folder (two actors, two update threads, seed 1): its
/// metrics without the timing columns.
fn train(name: &str, args: &[&str]) -> String {
    static RUNS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let run_dir = std::env::temp_dir().join(format!("praxis-golden-{name}-{}-{n}", std::process::id()));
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
    let _ = std::fs::remove_dir_all(&run_dir);
    got
}

/// The first cell where `got` differs from `want`, for the failure message.
fn first_difference(want: &str, got: &str) -> String {
    let header: Vec<&str> = want.lines().next().unwrap_or_default().split(',').collect();
    want.lines()
        .zip(got.lines())
        .enumerate()
        .find_map(|(row, (w, g))| {
            w.split(',')
                .zip(g.split(','))
                .enumerate()
                .find(|(_, (a, b))| a != b)
                .map(|(col, (a, b))| format!("row {row}, column {}: {a} against {b}", header.get(col).unwrap_or(&"?")))
        })
        .unwrap_or_else(|| "a different number of rows or columns".into())
}

/// Trains `args` and compares its metrics with the fixture `name` (or writes the
/// fixture, with PRAXIS_BLESS=1). Where this machine has no fixture, trains a second time
/// and compares the two runs instead.
fn golden(test: &str, name: &str, args: &[&str]) {
    let got = train(name, args);
    let path = fixture(name);
    if std::env::var_os("PRAXIS_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &got).unwrap();
        println!("blessed {}", path.display());
    } else if let Some(want) = recorded(test, name) {
        assert!(
            got == want,
            "{name}: metrics differ from {} ({})\nrecorded:\n{want}\nnow:\n{got}",
            path.display(),
            first_difference(&want, &got)
        );
    } else {
        let again = train(name, args);
        assert!(again == got, "{name}: two runs of one seed differ ({})\nfirst:\n{got}\nsecond:\n{again}", first_difference(&got, &again));
    }
}

#[test]
fn reach_ppo_reproduces_its_recorded_metrics() {
    golden(
        "reach_ppo_reproduces_its_recorded_metrics",
        "reach-ppo",
        &["--task", "reach", "--algo", "ppo", "--epochs", "3", "--steps-per-epoch", "2048"],
    );
}

/// A 3-epoch skill-based run of `algo` on `task`/`variant` with the tests' block skills.
fn golden_skill_run(test: &str, name: &str, task: &str, variant: &str, algo: &str) {
    let args = skill_run_args(task, variant, algo);
    golden(test, name, &args.iter().map(String::as_str).collect::<Vec<_>>());
}

fn skill_run_args(task: &str, variant: &str, algo: &str) -> Vec<String> {
    let skills = common::block_skills();
    ["--task", task, "--variant", variant, "--algo", algo, "--epochs", "3", "--steps-per-epoch", "4096", "--skills"]
        .into_iter()
        .map(String::from)
        .chain([skills.display().to_string()])
        .collect()
}

#[test]
fn downstream_slippery_push_dsr_reproduces_its_recorded_metrics() {
    golden_skill_run(
        "downstream_slippery_push_dsr_reproduces_its_recorded_metrics",
        "slippery_push-downstream-dsr",
        "slippery_push",
        "downstream",
        "dsr",
    );
}

/// The paper's slippery_push changes what Praxis's downstream one changes (docs/tasks.md),
/// so the main job, which now runs it, trains number for number as the dsr golden run.
#[test]
fn the_papers_slippery_push_trains_bit_for_bit_as_the_downstream_one() {
    if std::env::var_os("PRAXIS_BLESS").is_some() {
        return; // a comparison of two variants, not a fixture
    }
    let args = |variant| skill_run_args("slippery_push", variant, "dsr");
    let paper = train("slippery_push-paper-dsr", &args("paper").iter().map(String::as_str).collect::<Vec<_>>());
    let test = "the_papers_slippery_push_trains_bit_for_bit_as_the_downstream_one";
    let downstream = recorded(test, "slippery_push-downstream-dsr")
        .unwrap_or_else(|| train("slippery_push-downstream-dsr", &args("downstream").iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(paper == downstream, "paper and downstream slippery_push differ ({})", first_difference(&downstream, &paper));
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
    let skills = common::block_skills();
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
    let test = "downstream_slippery_push_dsr_killed_and_resumed_reproduces_its_recorded_metrics";
    let name = "slippery_push-downstream-dsr";
    // Without a fixture, the same run uninterrupted is the reference.
    let (want, reference) = match recorded(test, name) {
        Some(want) => (want, "the uninterrupted run's fixture"),
        None => {
            let args = skill_run_args("slippery_push", "downstream", "dsr");
            (self::train(name, &args.iter().map(String::as_str).collect::<Vec<_>>()), "the same run uninterrupted")
        }
    };
    let got = comparable_metrics(&run_dir);
    assert!(got == want, "the resumed run's metrics differ from {reference} ({})", first_difference(&want, &got));
    let _ = std::fs::remove_dir_all(&run_dir);
}

#[test]
fn table_cleanup_reskill_reproduces_its_recorded_metrics() {
    golden_skill_run(
        "table_cleanup_reskill_reproduces_its_recorded_metrics",
        "table_cleanup-source-reskill",
        "table_cleanup",
        "source",
        "reskill",
    );
}

/// Several skill resolutions: the actors choose a resolution and its skill per segment.
#[test]
fn table_cleanup_multires_dsr_reproduces_its_recorded_metrics() {
    let skills = common::block_multires_skills();
    let args = [
        "--task",
        "table_cleanup",
        "--variant",
        "source",
        "--algo",
        "multires_dsr",
        "--epochs",
        "3",
        "--steps-per-epoch",
        "4096",
        "--skills",
    ];
    let args: Vec<&str> = args.into_iter().chain([skills.to_str().unwrap()]).collect();
    golden("table_cleanup_multires_dsr_reproduces_its_recorded_metrics", "table_cleanup-source-multires_dsr", &args);
}

/// HiPPO from scratch: random periods, a categorical manager, the time-remaining input;
/// the skill policy on the whole observation (`hippo.bottleneck = false`, as the fixtures
/// were recorded; the bottleneck, on by default, is the skill input's first entries of the
/// same network, unit-tested in the learner).
#[test]
fn pyramid_stack_hippo_reproduces_its_recorded_metrics() {
    golden(
        "pyramid_stack_hippo_reproduces_its_recorded_metrics",
        "pyramid_stack-source-hippo",
        &[
            "--task",
            "pyramid_stack",
            "--variant",
            "source",
            "--algo",
            "hippo",
            "--epochs",
            "3",
            "--steps-per-epoch",
            "4096",
            "--set",
            "hippo.bottleneck=false",
        ],
    );
}
