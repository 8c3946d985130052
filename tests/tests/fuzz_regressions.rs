//! Every case in `fuzz/regressions/<target>/` (each crash a fuzz target found, kept once
//! fixed) replayed through the target's body, the same function the fuzz target calls.

use std::path::PathBuf;

fn regressions() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/regressions")
}

#[test]
fn every_fuzz_regression_case_passes_its_target() {
    let mut targets: Vec<(&str, praxis_proto::fuzzing::Target)> = praxis_proto::fuzzing::TARGETS.to_vec();
    targets.push(("policy_blob", praxis_policy::fuzzing::policy_blob));
    let mut replayed = 0;
    for folder in std::fs::read_dir(regressions()).expect("fuzz/regressions exists").flatten() {
        let name = folder.file_name().to_string_lossy().into_owned();
        let target = targets.iter().find(|(t, _)| *t == name).unwrap_or_else(|| panic!("fuzz/regressions/{name} names no fuzz target"));
        for case in std::fs::read_dir(folder.path()).unwrap().flatten() {
            let bytes = std::fs::read(case.path()).unwrap();
            let outcome = std::panic::catch_unwind(|| (target.1)(&bytes));
            assert!(outcome.is_ok(), "fuzz/regressions/{name}/{} fails its target again", case.file_name().to_string_lossy());
            replayed += 1;
        }
    }
    assert!(replayed > 0, "no regression case was replayed");
}

/// The actor_state case is refused for the reason it was found (a nonzero reserved field,
/// which decoded and re-encoded as zero before the check); zeroed, the same bytes decode
/// and round-trip.
#[test]
fn the_actor_state_case_is_the_one_the_reserved_check_refuses() {
    let bytes = std::fs::read(regressions().join("actor_state/reserved-field-not-zero")).unwrap();
    let shape = praxis_proto::actor_state::Shape { envs: 0, obs_dim: 0, act_dim: 1, max_episode_steps: 16 };
    assert_eq!(
        praxis_proto::actor_state::ActorState::decode(&bytes[1..], shape),
        Err(praxis_proto::actor_state::StateError::Reserved(0x8e31))
    );
    // With the reserved field zeroed, the same bytes decode and round-trip.
    let mut fixed = bytes[1..].to_vec();
    fixed[6..8].copy_from_slice(&[0, 0]);
    let state = praxis_proto::actor_state::ActorState::decode(&fixed, shape).expect("a valid empty state");
    assert_eq!(state.encode(), fixed);
}
