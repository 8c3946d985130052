//! `praxis bench chaos` on `reach`: one run under a seeded schedule of eight faults of
//! every kind — actors SIGKILLed and SIGSTOPped past the learner's patience, the
//! learner and the coordinator (`praxis serve`) SIGKILLed and the run resumed, the fleet
//! scaled — loses nothing: metrics.csv holds every epoch once, no segment of another
//! version reached an update, the step counts add up, and neither shared memory nor a
//! process of the run is left.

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
