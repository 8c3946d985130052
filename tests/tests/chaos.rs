//! `praxis bench chaos` for two minutes on `reach`: one run under a seeded schedule of
//! every fault kind — actors SIGKILLed and SIGSTOPped past the learner's patience, the
//! learner and the coordinator (`praxis serve`) SIGKILLed and the run resumed, the fleet
//! scaled — loses nothing: metrics.csv holds every epoch once, no segment of another
//! version reached an update, the step counts add up, and neither shared memory nor a
//! process of the run is left.

mod common;

use std::process::Command;
use std::time::Duration;

use common::{OutputWithin, PRAXIS};

#[test]
fn two_minutes_of_every_fault_kind_on_reach_lose_nothing() {
    let output = Command::new(PRAXIS)
        .args(["bench", "chaos", "--task", "reach", "--minutes", "2", "--seed", "3"])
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
    for kind in ["kill_actor", "stall_actor", "scale", "kill_learner", "kill_coordinator"] {
        assert!(verdict["faults"][kind].as_u64().unwrap() >= 1, "no {kind} fault was injected: {line}");
    }
    assert!(verdict["epochs_completed"].as_u64().unwrap() >= 10, "the run hardly trained: {line}");
    assert!(output.status.success(), "{line}\n{}", String::from_utf8_lossy(&output.stderr));
}
