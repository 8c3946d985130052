//! A learner killed right after a checkpoint's rename — the new folder in place, `latest`
//! not yet naming it — leaves checkpoints that verify, and the run resumes from one.
//! Its own test binary: the fault is set in the environment every learner here inherits.

mod common;

use common::*;
use praxis_proto::grpc::{ResumeRunRequest, RunState};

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
