//! `praxis bench chaos` on `reach`: one run under a seeded schedule of eight faults of
//! every kind — actors SIGKILLed and SIGSTOPped past the learner's patience, the
//! learner and the coordinator (`praxis serve`) SIGKILLed and the run resumed, the fleet
//! scaled — loses nothing: metrics.csv holds every epoch once, no segment of another
//! version reached an update, the step counts add up, and neither shared memory nor a
//! process of the run is left. And `praxis bench speed` runs its pairs end to end (what
//! it measures is reported, never asserted).

mod common;

use std::process::Command;
use std::time::Duration;

use common::{OutputWithin, PRAXIS};

#[test]
fn eight_faults_of_every_kind_on_reach_lose_nothing() {
    // The count decides what is tested; the minutes are only a cap for a hung run.
    let output = Command::new(PRAXIS)
        .args(["bench", "chaos", "--task", "reach", "--faults", "8", "--minutes", "12", "--seed", "3"])
        .output_within(Duration::from_secs(900));
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("no JSON line from the chaos bench:\n{stdout}\n{}", String::from_utf8_lossy(&output.stderr)));
    let verdict: serde_json::Value = serde_json::from_str(line).unwrap();
    for field in ["epochs_missing", "epochs_duplicated", "wrong_version_accepted", "steps_mismatch_epochs", "shm_left", "orphans"] {
        assert_eq!(verdict[field], 0, "{field} must be 0: {line}");
    }
    let kinds = ["kill_actor", "stall_actor", "scale", "kill_learner", "kill_coordinator"];
    for kind in kinds {
        assert!(verdict["faults"][kind].as_u64().unwrap() >= 1, "no {kind} fault was injected: {line}");
    }
    assert_eq!(kinds.iter().map(|k| verdict["faults"][k].as_u64().unwrap()).sum::<u64>(), 8, "eight faults: {line}");
    // Each fault waits for the run's next epoch.
    assert!(verdict["epochs_completed"].as_u64().unwrap() >= 9, "an epoch after every fault: {line}");
    assert!(output.status.success(), "{line}\n{}", String::from_utf8_lossy(&output.stderr));
}

#[test]
fn bench_speed_runs_both_binaries_in_turns_and_records_every_run() {
    let out = std::env::temp_dir().join(format!("praxis-bench-speed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // This build against itself: the harness, not a speed, is under test.
    let output = Command::new(PRAXIS)
        .args(["bench", "speed", "--baseline", PRAXIS, "--pairs", "2", "--epochs", "3", "--algos", "ppo", "--out"])
        .arg(&out)
        .output_within(Duration::from_secs(600));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let records: Vec<serde_json::Value> =
        std::fs::read_to_string(out.join("speed.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Two pairs, the baseline first in the first and second in the second.
    let order: Vec<(u64, &str)> = records.iter().map(|r| (r["pair"].as_u64().unwrap(), r["binary"].as_str().unwrap())).collect();
    assert_eq!(order, [(0, "baseline"), (0, "this"), (1, "this"), (1, "baseline")], "{stdout}");
    for record in &records {
        for field in ["sps_train", "collect_s", "update_s", "update_per_collect", "learner_per_collect"] {
            assert!(record[field].as_f64().is_some_and(|v| v > 0.0), "{field} of {record}");
        }
        assert_eq!(record["algo"], "ppo");
    }
    assert!(stdout.lines().any(|l| l.starts_with("| ppo | ")), "{stdout}");
    let _ = std::fs::remove_dir_all(&out);
}
