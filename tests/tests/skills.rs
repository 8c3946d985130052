//! Skill extraction and the skill-based algorithms end to end: `praxis pretrain` as a real
//! process on recorded demonstrations, then DSR on the real runtime (a coordinator on
//! 127.0.0.1:0, a learner and actor processes over iceoryx2).

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use common::*;
use praxis_proto::grpc::{RunSpec, RunState};
use praxis_proto::skills::SkillsFile;

/// Settings of the CI-sized skills (the defaults of `praxis pretrain` are 600 episodes and
/// 3000 steps; these keep the test to about a minute on 2 cores).
const PRETRAIN: &[&str] = &["pretrain", "--dataset", "block", "--episodes", "300", "--steps", "1500", "--bc-steps", "300"];

/// The skills file, made once per test binary (and cached under the target folder).
fn skills() -> &'static PathBuf {
    static SKILLS: OnceLock<PathBuf> = OnceLock::new();
    SKILLS.get_or_init(|| {
        let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("praxis-cache");
        let output = Command::new(PRAXIS).args(PRETRAIN).arg("--cache-dir").arg(&cache).output().expect("praxis pretrain should start");
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(output.status.success(), "pretrain failed: {stdout}\n{}", String::from_utf8_lossy(&output.stderr));
        let line = stdout.lines().find(|l| l.starts_with("skills: ") || l.starts_with("cached skills: ")).expect("pretrain names its file");
        let path = line.split_once("skills: ").unwrap().1.split(" (").next().unwrap();
        PathBuf::from(path)
    })
}

#[test]
fn pretrained_skills_reproduce_held_out_demonstrations_and_are_reused_by_content() {
    let path = skills();
    let file = SkillsFile::read(path).unwrap();
    let v = &file.meta.validation;
    println!("validation: {v:?}");
    // The decoder, given the posterior of a held-out segment, reproduces its actions far
    // better than the mean action does: the VAE learned something.
    assert!(v.reconstruction_mse < 0.5 * v.mean_action_mse, "{v:?}");
    assert!(v.segments > 100, "{v:?}");
    assert_eq!((file.meta.horizon, file.meta.obs_dim, file.meta.latent_dim), (10, 25, 4));
    for task in ["slippery_push", "table_cleanup", "pyramid_stack"] {
        assert!(file.section(&format!("bc/{task}")).is_ok(), "a BC policy for {task}");
    }
    // A second call with the same inputs is answered from the cache.
    let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("praxis-cache");
    let output = Command::new(PRAXIS).args(PRETRAIN).arg("--cache-dir").arg(&cache).output().unwrap();
    assert!(String::from_utf8_lossy(&output.stdout).contains("cached skills"), "{}", String::from_utf8_lossy(&output.stdout));
}

#[test]
fn bad_skills_files_are_refused_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("praxis-badskills-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let torn = dir.join("torn.bin");
    let bytes = std::fs::read(skills()).unwrap();
    std::fs::write(&torn, &bytes[..bytes.len() / 2]).unwrap();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let server = TestServer::start("badskills").await;
        let mut client = server.client().await;
        for (skills, task, segment_steps, needle) in [
            (String::new(), "slippery_push", 0, "skills"),
            (torn.display().to_string(), "slippery_push", 0, "checksum"),
            (dir.join("missing.bin").display().to_string(), "slippery_push", 0, "No such file"),
            (skills().display().to_string(), "complex_hook", 0, "43"),
            (skills().display().to_string(), "slippery_push", 16, "segment_steps"),
        ] {
            let spec = RunSpec { task: task.into(), algo: "dsr".into(), skills, segment_steps, actors: 1, ..Default::default() };
            let status = client
                .start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) })
                .await
                .expect_err("a bad skills file should be refused");
            assert_eq!(status.code(), tonic::Code::InvalidArgument);
            assert!(status.message().contains(needle), "{needle}: {}", status.message());
        }
    });
    std::fs::remove_dir_all(dir).unwrap();
}

/// DSR on the real runtime for a CI-sized budget. What is asserted is what holds at this
/// size on every seed tried: every epoch is one weight version with every step accounted
/// for, α starts at ≈ 0 (every (s, z) is novel to the predictor) and rises as the
/// predictor learns the visited pairs, and both PPO levels update. A success
/// *improvement* is not asserted: at this budget it is not there (on source
/// slippery_push success falls from ~0.35 to ~0.2 while α opens; see the issue note and
/// `praxis bench learn`), and a test tuned to one seed's luck would prove nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dsr_runs_on_the_runtime_and_alpha_rises_as_the_predictor_learns() {
    let skills = tokio::task::spawn_blocking(|| skills().clone()).await.unwrap();
    let server = TestServer::start("dsrlearn").await;
    let mut client = server.client().await;
    let spec = RunSpec {
        run_id: "dsrlearn".into(),
        task: "slippery_push".into(),
        variant: "source".into(),
        algo: "dsr".into(),
        actors: 2,
        epochs: 10,
        steps_per_epoch: 4096,
        seed: 1,
        skills: skills.display().to_string(),
        ..Default::default()
    };
    let status = start(&mut client, spec).await;
    assert_eq!(status.processes.len(), 3, "{status:?}");
    let (epochs, status) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
    assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
    assert_eq!(epochs.len(), 10);
    let rates: Vec<f64> = epochs.iter().map(|e| e.success_rate).collect();
    let alphas: Vec<f64> = epochs.iter().map(|e| e.scalars["alpha/mean"]).collect();
    println!("success per epoch: {rates:?}\nmean alpha per epoch: {alphas:?}");
    for (index, epoch) in epochs.iter().enumerate() {
        assert_eq!(epoch.policy_version, index as u64 + 1);
        assert_eq!(epoch.env_steps, epoch.actor_reported_steps);
        assert_eq!((epoch.rejected_stale, epoch.rejected_malformed), (0, 0));
        for key in ["high/policy_loss", "low/policy_loss", "rnd/error_after", "high/transitions"] {
            assert!(epoch.scalars.contains_key(key), "{key} missing in epoch {}", epoch.epoch);
        }
        // One TA-MDP transition per skill: about steps / H of them.
        let transitions = epoch.scalars["high/transitions"];
        assert!((4096.0 / 10.0..4096.0 / 10.0 * 1.5).contains(&transitions), "{transitions}");
    }
    assert!(alphas[0] < 0.05, "the untrained predictor finds every pair novel: {alphas:?}");
    assert!(alphas[9] > 0.3 && alphas[9] > alphas[1], "α rises as pairs are refined: {alphas:?}");
    let errors: Vec<f64> = epochs.iter().map(|e| e.scalars["rnd/error_p50"]).collect();
    assert!(errors[9] < 0.2 * errors[0], "the predictor learns the visited pairs: {errors:?}");
    // The hierarchical policy evaluates deterministically from its checkpoint.
    let evaluation = client
        .evaluate(praxis_proto::grpc::EvaluateRequest { run_id: status.run_id.clone(), episodes: 10, ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (10, 10), "{evaluation:?}");
    assert!((0.0..=1.0).contains(&evaluation.success_rate) && evaluation.mean_length > 0.0, "{evaluation:?}");
    println!("deterministic evaluation: {evaluation:?}");
    let mean = |r: &[f64]| r.iter().sum::<f64>() / r.len() as f64;
    assert!(mean(&rates) > 0.05, "the skills solve the source task sometimes: {rates:?}");
    assert_nothing_left(&status);
}
