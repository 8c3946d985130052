//! A learner killed right after a checkpoint's rename — the new folder in place, `latest`
//! not yet naming it — leaves checkpoints that verify, and the run resumes from one; a
//! coordinator killed while a resume rewrites `config.toml` leaves a run that is found
//! again and resumes; an update that turns non-finite fails its run naming the epoch and
//! the quantity, and leaves the last checkpoint the run's. Its own test binary: the learner's fault is set in the environment
//! every in-process learner here inherits (the `praxis serve` processes drop it).

mod common;

use common::*;
use praxis_proto::grpc::{GetRunRequest, ResumeRunRequest, RunState, StopRunRequest};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_learner_killed_right_after_a_checkpoint_rename_leaves_checkpoints_that_verify_and_resume() {
    // SAFETY: the only test of this binary, before any process or thread that reads the
    // environment is started.
    unsafe { std::env::set_var("PRAXIS_FAULT_KILL_AFTER_CHECKPOINT_RENAME", "3") };
    let server = TestServer::start("durability").await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec("durability", 1, 6, 2048)).await;
    let (_, ended) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
    assert_eq!(ended.state, RunState::Failed as i32, "the learner was killed at its fault point: {ended:?}");
    let run_dir = std::path::PathBuf::from(&ended.run_dir);
    let checkpoints = run_dir.join("checkpoints");
    // Epoch 3's folder was renamed into place, whole; the pointer still names epoch 2.
    assert_eq!(std::fs::read_to_string(checkpoints.join("latest")).unwrap().trim(), "epoch-000002");
    for epoch in ["epoch-000002", "epoch-000003"] {
        praxis_proto::checkpoint::verify(&checkpoints.join(epoch)).unwrap_or_else(|e| panic!("{epoch} does not verify: {e}"));
    }
    let (resumable, passed_over) = praxis_proto::checkpoint::resumable(&run_dir).unwrap();
    assert!(passed_over.is_empty(), "{passed_over:?}");
    praxis_proto::checkpoint::verify(&resumable).unwrap();
    // SAFETY: as above; the killed learner is gone and no other thread reads it.
    unsafe { std::env::remove_var("PRAXIS_FAULT_KILL_AFTER_CHECKPOINT_RENAME") };
    let resumed = client.resume_run(ResumeRunRequest { run_dir: ended.run_id.clone(), actors: 0 }).await;
    let resumed = resumed.expect("the run resumes").into_inner();
    let (_, done) = watch_to_end(&mut client, &resumed.run_id, |_| {}).await;
    assert_eq!((done.state, done.epoch), (RunState::Completed as i32, 6), "{done:?}");
    server.shutdown().await;
}

/// A real `praxis serve` starts a run and stops it after 2 epochs; a second one, with the
/// fault point set, is SIGKILLed by it while ResumeRun rewrites the run's `config.toml`
/// (the new text synced, not yet renamed over the old); a third finds the run in its
/// folder, resumes it, and it completes its epochs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_coordinator_killed_during_a_resumes_config_rewrite_leaves_a_run_found_again_and_resumable() {
    let runs = std::env::temp_dir().join(format!("praxis-config-rewrite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    std::fs::create_dir_all(&runs).unwrap();
    let (first, address) = serve_locally(&runs);
    let mut first = KillOnDrop(first);
    let mut client = connect(&address).await;
    let status = start(&mut client, reach_spec("config-rewrite", 1, 8, 2048)).await;
    let run_id = status.run_id.clone();
    wait_for_status(&mut client, &run_id, "epoch 2", std::time::Duration::from_secs(300), |s| s.epoch >= 2).await;
    client.stop_run(StopRunRequest { run_id: run_id.clone() }).await.unwrap();
    wait_for_status(&mut client, &run_id, "the stop", std::time::Duration::from_secs(120), |s| s.state == RunState::Stopped as i32).await;
    first.0.kill().unwrap();
    first.0.wait().unwrap();
    let config_path = runs.join(&run_id).join("config.toml");
    let before = std::fs::read_to_string(&config_path).unwrap();

    let (faulty, address) = serve_locally_with(&runs, &[("PRAXIS_FAULT_KILL_IN_CONFIG_REWRITE", "1")]);
    let mut faulty = KillOnDrop(faulty);
    let mut client = connect(&address).await;
    let refused = client.resume_run(ResumeRunRequest { run_dir: run_id.clone(), actors: 0 }).await;
    assert!(refused.is_err(), "the coordinator died in the rewrite: {refused:?}");
    let exit = faulty.0.wait().unwrap();
    assert_eq!(std::os::unix::process::ExitStatusExt::signal(&exit), Some(libc::SIGKILL), "{exit:?}");
    assert_eq!(std::fs::read_to_string(&config_path).unwrap(), before, "the old config.toml is whole");
    let leftovers: Vec<_> = std::fs::read_dir(runs.join(&run_id)).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(
        leftovers.iter().any(|n| n.to_string_lossy().starts_with("config.toml.tmp-")),
        "the fault struck after the new text was written: {leftovers:?}"
    );

    let (third, address) = serve_locally(&runs);
    let _third = KillOnDrop(third);
    let mut client = connect(&address).await;
    let found = client.get_run(GetRunRequest { run_id: run_id.clone() }).await.expect("the run is found again").into_inner();
    assert!(found.state != RunState::Running as i32 && (2..8).contains(&found.epoch), "{found:?}");
    let resumed = client.resume_run(ResumeRunRequest { run_dir: run_id.clone(), actors: 0 }).await.expect("the run resumes").into_inner();
    let (_, done) = watch_to_end(&mut client, &resumed.run_id, |_| {}).await;
    assert_eq!((done.state, done.epoch), (RunState::Completed as i32, 8), "{done:?}");
    let leftovers: Vec<_> = std::fs::read_dir(runs.join(&run_id)).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(!leftovers.iter().any(|n| n.to_string_lossy().starts_with("config.toml.tmp-")), "{leftovers:?}");
    let _ = std::fs::remove_dir_all(&runs);
}

/// A `praxis serve` child killed and reaped when the test ends, also by a failed assertion.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A real `praxis serve` whose learners have the fault point that makes every reward of
/// epoch 3 3e38 after collection: the update turns non-finite, so the run fails naming the
/// epoch and the quantity, epoch 3 leaves no row and no checkpoint, and epoch 2's
/// checkpoint is still the one `latest` names, verifying.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_non_finite_update_fails_the_run_naming_it_and_leaves_the_last_checkpoint_good() {
    let runs = std::env::temp_dir().join(format!("praxis-nonfinite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    std::fs::create_dir_all(&runs).unwrap();
    let (served, address) = serve_locally_with(&runs, &[("PRAXIS_FAULT_POISON_REWARDS_AT_EPOCH", "3")]);
    let _served = KillOnDrop(served);
    let mut client = connect(&address).await;
    let status = start(&mut client, reach_spec("nonfinite", 1, 6, 2048)).await;
    let run_id = status.run_id.clone();
    let failed = std::time::Duration::from_secs(300);
    wait_for_status(&mut client, &run_id, "the failure", failed, |s| s.state == RunState::Failed as i32).await;
    let status = client.get_run(GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
    assert!(status.error.contains("epoch 3's update made") && status.error.contains("non-finite"), "{}", status.error);
    let run_dir = std::path::PathBuf::from(&status.run_dir);
    let checkpoints = run_dir.join("checkpoints");
    assert_eq!(std::fs::read_to_string(checkpoints.join("latest")).unwrap().trim(), "epoch-000002");
    assert!(!checkpoints.join("epoch-000003").exists(), "the discarded update was checkpointed");
    praxis_proto::checkpoint::verify(&checkpoints.join("epoch-000002")).unwrap();
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + 2, "a header and epochs 1 and 2: {metrics}");
    let _ = std::fs::remove_dir_all(&runs);
}
