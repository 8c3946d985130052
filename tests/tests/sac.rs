//! The SAC learners end to end: a coordinator on 127.0.0.1:0, a learner and actor
//! processes over iceoryx2 — the off-policy learners on the epoch protocol, their replay
//! buffers filled at each epoch's boundary. `sac` learns `reach` within 200,000 env steps,
//! its checkpoints share the buffer's blocks on disk, and its checkpoint evaluates
//! deterministically; `spirl_sac`, and `skill_critic` with its warm start, improve on the
//! skills they start from on a source block task, and `skill_critic` without it (the DSR
//! paper's setting) runs, checkpoints and evaluates. (Their exact resumes are in
//! `runtime.rs`.)

mod common;

use common::*;
use praxis_proto::grpc::{EvaluateRequest, RunSpec, RunState, SacOverrides};

/// Epochs of the `spirl_sac` test: 163,840 env steps, about 16,400 skills.
const SPIRL_EPOCHS: u32 = 40;

/// `spirl_sac` at the SPiRL code's settings but critics 64 wide and a warm-up of one
/// epoch's skills (400) instead of 5000, which alone would take 12 of the 40 epochs.
fn spirl_spec(seed: u64, skills: &std::path::Path) -> RunSpec {
    RunSpec {
        skills: skills.display().to_string(),
        sac: Some(SacOverrides { hidden: Some(64), learning_starts: Some(400), ..Default::default() }),
        ..learning_spec(&format!("spirl-sac{seed}"), "table_cleanup", "source", "spirl_sac", SPIRL_EPOCHS, seed)
    }
}

/// `spirl_sac` on source table_cleanup from the tests' block skills, seeds 1 and 2: the mean
/// success of the last 5 epochs minus that of the first 5 (the prior's, which π starts
/// as), averaged over the seeds, is above +10 points. Measured (AMD EPYC, AVX-512): +24.8
/// (seed 1) and +27.9 (seed 2) points, mean +26.3, while α fell from 1 to about 0.05.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spirl_sac_improves_on_the_skill_prior_it_starts_from_on_a_source_block_task() {
    let skills = tokio::task::spawn_blocking(|| block_skills().clone()).await.unwrap();
    let server = TestServer::start("spirl-sac").await;
    let client = server.client().await;
    let runs = run_all(&client, (1..=2).map(|seed| spirl_spec(seed, &skills)).collect()).await;
    for (epochs, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_eq!(epochs.len(), SPIRL_EPOCHS as usize);
        // One gradient step per skill from the first epoch on, and the policy moves away
        // from the prior as α falls.
        for epoch in epochs {
            let (steps, buffer) = (epoch.scalars["sac/gradient_steps"], epoch.scalars["sac/buffer_transitions"]);
            assert!((400.0..=4096.0 / 8.0).contains(&steps), "epoch {}: {steps} steps", epoch.epoch);
            assert!(buffer > 0.0 && epoch.scalars["high/prior_kl"].is_finite(), "{epoch:?}");
        }
        let (first, last) = (&epochs[0].scalars, &epochs.last().unwrap().scalars);
        assert!(last["sac/alpha"] < first["sac/alpha"] && last["high/prior_kl"] > first["high/prior_kl"], "{first:?} → {last:?}");
        assert_nothing_left(status);
    }
    assert_mean_gain("spirl_sac on source table_cleanup", &runs, 5, 0.10);
    server.shutdown().await;
}

/// 200,704 env steps.
const EPOCHS: u32 = 49;

/// The paper's `sac` but 64 wide, a step per 4 env steps and α starting at 0.01, so that a
/// run takes about two minutes here (at the defaults, 256 wide and a step per env step, an
/// epoch's update takes 50 s); docs/algorithms.md says why α starts low on sparse rewards.
fn spec(seed: u64) -> RunSpec {
    RunSpec {
        sac: Some(SacOverrides {
            hidden: Some(64),
            updates_per_step: Some(0.25),
            learning_starts: Some(4096),
            init_alpha: Some(0.01),
            ..Default::default()
        }),
        // No run id of another test of this binary contains it (the leftover check matches names).
        ..learning_spec(&format!("sac-reach{seed}"), "reach", "source", "sac", EPOCHS, seed)
    }
}

/// `sac` on reach, seeds 1 and 2: the mean of the last 3 epochs' success, averaged over
/// the seeds, is at least 90 %. Measured (AMD EPYC, AVX-512): seed 1 99.9 %, seed 2
/// 100.0 % (both at 100 % from about epoch 25, 100k env steps).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sac_learns_reach_within_200k_env_steps_and_its_checkpoint_evaluates_deterministically() {
    let server = TestServer::start("sac").await;
    let mut client = server.client().await;
    let runs = run_all(&client, (1..=2).map(spec).collect()).await;
    let mut finals = Vec::new();
    for (epochs, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_eq!(epochs.len(), EPOCHS as usize);
        let last = epochs.last().unwrap();
        assert!(last.total_env_steps <= 200_704, "{}", last.total_env_steps);
        // Gradient steps from the first epoch (its 4096 transitions are the warm-up), a
        // quarter of the env steps each epoch, and a buffer that holds every transition.
        for epoch in epochs {
            assert_eq!(epoch.scalars["sac/gradient_steps"], 1024.0, "epoch {}", epoch.epoch);
            assert_eq!(epoch.scalars["sac/buffer_transitions"], epoch.total_env_steps as f64, "epoch {}", epoch.epoch);
            assert!(epoch.scalars["losses/critic_loss"].is_finite() && epoch.scalars["sac/alpha"] > 0.0, "{epoch:?}");
        }
        let tail = &epochs[epochs.len() - 3..];
        finals.push(tail.iter().map(|e| e.success_rate).sum::<f64>() / 3.0);
        assert_nothing_left(status);
    }
    let mean = finals.iter().sum::<f64>() / finals.len() as f64;
    println!("sac on reach: final success per seed {finals:?}, mean {mean:.3} (threshold 0.90)");
    assert!(mean >= 0.90, "mean final success {mean:.3} < 0.90 (per seed {finals:?})");

    // The checkpoints kept share the buffer's blocks: each epoch's block is one file on
    // disk however many checkpoints list it.
    let checkpoints = std::path::Path::new(&runs[0].1.run_dir).join("checkpoints");
    let latest = checkpoints.join(std::fs::read_to_string(checkpoints.join("latest")).unwrap().trim());
    let block = latest.join("replay-000001.f32");
    assert_eq!(std::fs::metadata(&block).unwrap().len(), 4096 * (2 * 12 + 4 + 2) * 4);
    {
        use std::os::unix::fs::MetadataExt;
        assert_eq!(std::fs::metadata(&block).unwrap().nlink(), 5, "one block, linked by the 5 checkpoints kept");
    }

    let request = EvaluateRequest { run_id: runs[0].1.run_id.clone(), episodes: 20, seed: 3, ..Default::default() };
    let evaluation = client.evaluate(request.clone()).await.unwrap().into_inner();
    let again = client.evaluate(request).await.unwrap().into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (20, EPOCHS), "{evaluation:?}");
    assert!(evaluation.success_rate >= 0.9, "the deterministic policy succeeds: {evaluation:?}");
    assert_eq!(again.success_rate.to_bits(), evaluation.success_rate.to_bits());
    assert_eq!(again.mean_return.to_bits(), evaluation.mean_return.to_bits());
    server.shutdown().await;
}

/// Epochs of the `skill_critic` test with its warm start.
const CRITIC_EPOCHS: u32 = 30;

/// `skill_critic` at the Skill-Critic code's settings but critics 64 wide and a warm-up of
/// one epoch's skills, as `spirl_spec`.
fn critic_spec(name: &str, seed: u64, epochs: u32, warm_start_epochs: u32, skills: &std::path::Path) -> RunSpec {
    RunSpec {
        skills: skills.display().to_string(),
        sac: Some(SacOverrides {
            hidden: Some(64),
            learning_starts: Some(400),
            warm_start_epochs: Some(warm_start_epochs),
            ..Default::default()
        }),
        ..learning_spec(&format!("{name}{seed}"), "table_cleanup", "source", "skill_critic", epochs, seed)
    }
}

/// `skill_critic` with a warm start of 10 epochs on source table_cleanup, seeds 1 and 2:
/// the last 5 epochs' success minus the first 5's, averaged over the seeds, is above +5
/// points; the low level's policy trains only after the warm start. Measured (AMD EPYC,
/// AVX-512): +10.0 (seed 1) and +12.0 (seed 2) points, mean +11.0.
///
/// Without the warm start (the DSR paper's setting, where the paper reports Skill-Critic
/// collapses) one seed runs 6 epochs end to end, both levels training from the first, and
/// its checkpoint evaluates; no gain is asserted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn skill_critic_improves_with_its_warm_start_and_runs_without_it() {
    let skills = tokio::task::spawn_blocking(|| block_skills().clone()).await.unwrap();
    let server = TestServer::start("skill-critic").await;
    let mut client = server.client().await;
    let mut specs: Vec<RunSpec> = (1..=2).map(|seed| critic_spec("skill-critic-warm", seed, CRITIC_EPOCHS, 10, &skills)).collect();
    specs.push(critic_spec("skill-critic-cold", 3, 6, 0, &skills));
    let mut runs = run_all(&client, specs).await;
    let cold = runs.pop().unwrap();
    for (epochs, status) in runs.iter().chain([&cold]) {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        let warm = if epochs.len() == CRITIC_EPOCHS as usize { 10 } else { 0 };
        for epoch in epochs {
            let trained = epoch.scalars["sac/low_policy_trained"];
            assert_eq!(trained, f64::from(u8::from(epoch.epoch > warm)), "epoch {} of {}", epoch.epoch, status.run_id);
            let low_steps = epoch.scalars["low/critic_loss"];
            assert!(low_steps.is_finite() && epoch.scalars["low/prior_kl"].is_finite(), "{epoch:?}");
            assert!(epoch.scalars["sac/low_buffer_transitions"] >= epoch.scalars["sac/buffer_transitions"], "{epoch:?}");
        }
        assert_nothing_left(status);
    }
    assert_eq!(cold.0.len(), 6);
    assert_mean_gain("skill_critic with a 10-epoch warm start on source table_cleanup", &runs, 5, 0.05);

    let request = EvaluateRequest { run_id: cold.1.run_id.clone(), episodes: 10, seed: 3, ..Default::default() };
    let evaluation = client.evaluate(request).await.unwrap().into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (10, 6), "{evaluation:?}");
    assert!((0.0..=1.0).contains(&evaluation.success_rate));
    server.shutdown().await;
}
