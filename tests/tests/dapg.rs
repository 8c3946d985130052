//! DAPG end to end: a coordinator on 127.0.0.1:0, a learner and actor processes over
//! iceoryx2 running `dapg` on a source block task from the tests' block skills file — its
//! behaviour-cloned policy and the demonstrations it was cloned on. The BC term's weight
//! decays as configured, the run improves on the policy it started from, and its
//! checkpoint evaluates deterministically. (Its exact resume is in `runtime.rs`.)

mod common;

use common::*;
use praxis_proto::grpc::{DapgOverrides, EvaluateRequest, RunSpec, RunState};

const EPOCHS: u32 = 20;

fn spec(seed: u64, skills: &std::path::Path) -> RunSpec {
    RunSpec {
        skills: skills.display().to_string(),
        dapg: Some(DapgOverrides { bc_weight: Some(0.1), bc_decay: Some(0.9) }),
        ..learning_spec(&format!("dapg{seed}"), "slippery_push", "source", "dapg", EPOCHS, seed)
    }
}

/// `dapg` on source slippery_push, seeds 1 and 2, λ0 = 0.1, λ1 = 0.9, from the clone of the
/// demonstrations alone (as the DAPG paper's). Measured (last five epochs' success minus
/// the first five's, AMD EPYC, AVX2): +15.8 (seed 1) and +23.1 (seed 2) points, mean +19.4.
/// The test asserts a mean gain above +8 points.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dapg_improves_on_its_cloned_start_on_a_source_block_task_and_evaluates_deterministically() {
    let skills = tokio::task::spawn_blocking(|| block_skills().clone()).await.unwrap();
    let server = TestServer::start("dapg").await;
    let mut client = server.client().await;
    let runs = run_all(&client, (1..=2).map(|seed| spec(seed, &skills)).collect()).await;
    for (epochs, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_eq!(epochs.len(), EPOCHS as usize);
        for (k, epoch) in epochs.iter().enumerate() {
            assert_eq!(epoch.env_steps, epoch.actor_reported_steps);
            let weight = epoch.scalars["dapg/bc_weight"];
            assert!((weight - 0.1 * 0.9f64.powi(k as i32)).abs() < 1e-12, "epoch {}: λ = {weight}", epoch.epoch);
            assert!(epoch.scalars["losses/bc_loss"].is_finite(), "epoch {}", epoch.epoch);
        }
        assert_nothing_left(status);
    }
    assert_mean_gain("dapg on source slippery_push", &runs, 5, 0.08);

    let request = EvaluateRequest { run_id: runs[0].1.run_id.clone(), episodes: 20, seed: 3, ..Default::default() };
    let evaluation = client.evaluate(request.clone()).await.unwrap().into_inner();
    let again = client.evaluate(request).await.unwrap().into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (20, EPOCHS), "{evaluation:?}");
    assert_eq!(again.success_rate.to_bits(), evaluation.success_rate.to_bits());
    assert_eq!(again.mean_return.to_bits(), evaluation.mean_return.to_bits());
    server.shutdown().await;
}
