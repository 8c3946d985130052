//! Multi-resolution skills end to end: `praxis pretrain --horizons 5,10,20`, then a
//! coordinator on 127.0.0.1:0, a learner and actor processes over iceoryx2 running
//! `multires` on a source block task; its checkpoint evaluates deterministically, and a
//! one-resolution algo is refused the multi-resolution file by name.

mod common;

use common::*;
use praxis_proto::grpc::{EpochMetrics, EvaluateRequest, RunSpec, RunState, StartRunRequest};

const HORIZONS: [u32; 3] = [5, 10, 20];

fn spec(run_id: &str, algo: &str, epochs: u32, seed: u64, skills: &std::path::Path) -> RunSpec {
    RunSpec { skills: skills.display().to_string(), ..learning_spec(run_id, "table_cleanup", "source", algo, epochs, seed) }
}

/// Every epoch: one version, every step accounted for, a choice histogram over the three
/// resolutions that sums to one and segments no longer than the chosen horizons allow.
fn check_epochs(epochs: &[EpochMetrics]) {
    for (index, epoch) in epochs.iter().enumerate() {
        assert_eq!(epoch.policy_version, index as u64 + 1);
        assert_eq!(epoch.env_steps, epoch.actor_reported_steps);
        assert_eq!((epoch.rejected_stale, epoch.rejected_malformed), (0, 0));
        let s = &epoch.scalars;
        let fracs: Vec<f64> = HORIZONS.iter().map(|h| s[&format!("choice/frac_h{h}")]).collect();
        let steps: Vec<f64> = HORIZONS.iter().map(|h| s[&format!("choice/steps_frac_h{h}")]).collect();
        assert!((fracs.iter().sum::<f64>() - 1.0).abs() < 1e-9, "epoch {}: {fracs:?}", epoch.epoch);
        assert!((steps.iter().sum::<f64>() - 1.0).abs() < 1e-9, "epoch {}: {steps:?}", epoch.epoch);
        // A chosen skill runs at most its horizon: the mean duration is at most the
        // decision-weighted mean horizon (less where episodes and the epoch cut skills).
        let bound: f64 = fracs.iter().zip(HORIZONS).map(|(f, h)| f * f64::from(h)).sum();
        let duration = s["choice/duration_mean"];
        assert!(duration <= bound + 1e-9 && duration > 0.5 * bound, "epoch {}: duration {duration}, bound {bound}", epoch.epoch);
        assert_eq!(s["high/transitions"], epoch.segments_accepted as f64, "one decision per segment");
        for key in ["high/policy_loss", "high/value_loss", "high/approx_kl"] {
            assert!(s.get(key).is_some_and(|v| v.is_finite()), "epoch {}: {key} = {:?}", epoch.epoch, s.get(key));
        }
    }
    // The first epoch chooses near-uniformly: the choice starts with zeroed logits.
    for h in HORIZONS {
        let frac = epochs[0].scalars[&format!("choice/frac_h{h}")];
        assert!((0.2..0.47).contains(&frac), "epoch 1 chose H = {h} in {frac} of its decisions");
    }
}

/// `multires` on source table_cleanup with the test's skills (`--horizons 5,10,20 --steps
/// 1000`), seeds 1 and 2. Measured (last five epochs' success minus the first five's,
/// Intel Xeon, AVX-512): +10.6 (seed 1) and +11.4 (seed 2) points, mean +11.0 (on an
/// AVX2 AMD EPYC, other rounding and so other runs, +6.3 to +6.6 per seed). The test
/// asserts a mean gain above +5 points; the evaluation on seed 1.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multires_improves_on_a_source_block_task_and_evaluates_deterministically() {
    let skills = tokio::task::spawn_blocking(|| block_multires_skills().clone()).await.unwrap();
    let server = TestServer::start("multires").await;
    let mut client = server.client().await;

    // A one-resolution algo is refused the multi-resolution file, naming the field.
    let refused = client.start_run(StartRunRequest { spec: Some(spec("mrdsr", "dsr", 1, 1, &skills)) }).await.unwrap_err();
    assert_eq!(refused.code(), tonic::Code::InvalidArgument);
    assert!(refused.message().contains("skills") && refused.message().contains("--horizons 10"), "{}", refused.message());

    let runs = run_all(&client, (1..=2).map(|seed| spec(&format!("multires{seed}"), "multires", EPOCHS, seed, &skills)).collect()).await;
    for (epochs, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_eq!(status.processes.len(), 3, "{status:?}");
        assert_eq!(epochs.len(), EPOCHS as usize);
        check_epochs(epochs);
        assert_nothing_left(status);
    }
    assert_mean_gain("multires on source table_cleanup", &runs, 5, MARGIN);
    let status = &runs[0].1;

    let request = EvaluateRequest { run_id: status.run_id.clone(), episodes: 20, seed: 3, ..Default::default() };
    let evaluation = client.evaluate(request.clone()).await.unwrap().into_inner();
    let again = client.evaluate(request).await.unwrap().into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (20, EPOCHS), "{evaluation:?}");
    assert_eq!(again.success_rate.to_bits(), evaluation.success_rate.to_bits());
    assert_eq!(again.mean_length.to_bits(), evaluation.mean_length.to_bits());
    server.shutdown().await;
}

/// The run's length and the gain it must show over its first five epochs (measured: see
/// the test's note).
const EPOCHS: u32 = 20;
const MARGIN: f64 = 0.05;
