//! Skill extraction and the skill-based algorithms end to end: `praxis pretrain` as a real
//! process on recorded demonstrations, then DSR on the real runtime (a coordinator on
//! 127.0.0.1:0, a learner and actor processes over iceoryx2).

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::*;
use praxis_proto::grpc::{RunSpec, RunState};
use praxis_proto::skills::SkillsFile;

#[test]
fn pretrained_skills_reproduce_held_out_demonstrations_and_are_reused_by_content() {
    let path = block_skills();
    let file = SkillsFile::read(path).unwrap();
    let v = &file.meta.validation;
    println!("validation: {v:?}");
    // The decoder, given the posterior of a held-out segment, reproduces its actions far
    // better than the mean action does: the VAE learned something.
    // Measured (Intel Xeon, AVX-512): 0.018 against 0.252.
    assert!(v.reconstruction_mse < 0.5 * v.mean_action_mse, "{v:?}");
    assert!(v.segments > 100, "{v:?}");
    assert_eq!((file.meta.horizon, file.meta.obs_dim, file.meta.latent_dim), (10, 25, 4));
    for task in ["slippery_push", "table_cleanup", "pyramid_stack"] {
        assert!(file.section(&format!("bc/{task}")).is_ok(), "a BC policy for {task}");
    }
    // The block dataset keeps the paper's protocol (skills from the demonstrations only),
    // and the file records where the skills start as a policy on each task's source
    // episodes: above chance where the learning tests start from them. Measured (100
    // episodes each, Intel Xeon, AVX-512): slippery_push 21 %, table_cleanup 5 %,
    // pyramid_stack 1 %.
    let started = |task: &str| *v.skill_success.get(task).unwrap_or_else(|| panic!("no starting success for {task}: {v:?}"));
    assert!(started("slippery_push") >= 0.10, "the skills as a policy on slippery_push: {v:?}");
    assert!(started("table_cleanup") > 0.0, "the skills as a policy on table_cleanup: {v:?}");
    assert!(started("pyramid_stack") < started("slippery_push"), "the tower is the hardest start: {v:?}");
    // A second call with the same inputs is answered from the cache.
    let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("praxis-cache");
    let output = Command::new(PRAXIS).args(PRETRAIN).arg("--cache-dir").arg(&cache).output_within(COMMAND_TIMEOUT);
    assert!(String::from_utf8_lossy(&output.stdout).contains("cached skills"), "{}", String::from_utf8_lossy(&output.stdout));
}

/// `ppo_bc_dagger`'s starting point: each block task's DAgger clone, acting on its mean
/// action with the skills file's observation statistics (as `ppo_bc_dagger` continues it),
/// solves at least half of 40 fresh source episodes of its task (seeds the pretraining
/// never ran), and the file records what `praxis pretrain` measured the same way, above
/// what it measured of the clone of the demonstrations alone (`ppo_bc`'s start).
/// Measured (Intel Xeon, AVX-512): slippery_push 28, table_cleanup 34, pyramid_stack 40 of
/// 40 (pretrain: 74 / 98 / 97 % of 100, the offline clone 25 / 6 / 0 %); the test asserts
/// 20 of 40 and 50 %.
#[test]
fn dagger_cloned_policies_solve_half_of_their_source_tasks_and_more_than_the_offline_clone() {
    use praxis_actor::tasks::{Task, Variant};
    use praxis_learner::nets::{tensor2, to_vec};
    let file = SkillsFile::read(block_skills()).unwrap();
    let od = file.meta.obs_dim;
    let device = burn::tensor::Device::flex();
    let normaliser = praxis_learner::norm::ObsNormaliser::from_bytes(file.section("obs_norm").unwrap(), od).unwrap();
    for kind in [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack] {
        let policy = praxis_learner::skills::load_bc_dagger(&file, kind, &device).unwrap();
        let mut mean_action = |raw: &[f32], _: &[praxis_actor::scripted::RowOf]| {
            let mut obs = raw.to_vec();
            normaliser.apply(&mut obs);
            to_vec(policy.mean.forward(tensor2(obs, raw.len() / od, od, &device)))
        };
        let run = praxis_actor::scripted::expert_rollouts(kind, Variant::Source, 40, 0.0, 0x7e57, &mut mean_action).unwrap();
        let recorded = file.meta.validation.bc_dagger_success[kind.name()];
        let offline = file.meta.validation.bc_success[kind.name()];
        println!(
            "{}: {} of 40 episodes (pretrain measured {:.0} %, offline clone {:.0} %)",
            kind.name(),
            run.successes,
            100.0 * recorded,
            100.0 * offline
        );
        assert!(run.successes >= 20, "{}: the DAgger clone solved {} of 40 source episodes", kind.name(), run.successes);
        assert!(recorded >= 0.5, "{}: pretrain measured {recorded}", kind.name());
        assert!(offline < recorded, "{}: the offline clone {offline} against the DAgger clone {recorded}", kind.name());
    }
}

/// `praxis pretrain` refuses settings out of range before it records or trains anything,
/// naming the flag and the value.
#[test]
fn pretrain_refuses_bad_skill_dagger_settings_naming_the_flag() {
    let cache = std::env::temp_dir().join(format!("praxis-badpretrain-{}", std::process::id()));
    for (extra, needle) in [
        (&["--skill-dagger-rounds", "65"][..], "--skill-dagger-rounds 65: must be in 0..=64"),
        (
            &["--horizons", "5,10", "--skill-dagger-rounds", "2"][..],
            "--skill-dagger-rounds 2: the skills' DAgger is built for one resolution",
        ),
        (&["--dagger-rounds", "99"][..], "--dagger-rounds 99: must be in 0..=64"),
    ] {
        let output = Command::new(PRAXIS).args(PRETRAIN).args(extra).arg("--cache-dir").arg(&cache).output_within(COMMAND_TIMEOUT);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success() && stderr.contains(needle), "{extra:?}: {stderr}");
    }
    assert!(!cache.exists(), "nothing was recorded");
}

#[test]
fn bad_skills_files_are_refused_naming_the_field() {
    let dir = skills_root().join(format!("badskills-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let torn = dir.join("torn.bin");
    let bytes = std::fs::read(block_skills()).unwrap();
    std::fs::write(&torn, &bytes[..bytes.len() / 2]).unwrap();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let server = TestServer::start("badskills").await;
        let mut client = server.client().await;
        for (skills, task, segment_steps, needle) in [
            (String::new(), "slippery_push", 0, "skills"),
            (torn.display().to_string(), "slippery_push", 0, "checksum"),
            (dir.join("missing.bin").display().to_string(), "slippery_push", 0, "No such file"),
            (
                block_skills().display().to_string(),
                "complex_hook",
                0,
                "made for 25-dimensional observations (block dataset), task complex_hook has 43",
            ),
            (block_skills().display().to_string(), "slippery_push", 16, "segment_steps"),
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

/// A DSR run of `epochs` × 4096 env steps on two actors with the test's skills.
async fn dsr_spec(run_id: &str, task: &str, variant: &str, epochs: u32, seed: u64) -> RunSpec {
    let skills = tokio::task::spawn_blocking(|| block_skills().clone()).await.unwrap();
    RunSpec { skills: skills.display().to_string(), ..learning_spec(&format!("{run_id}{seed}"), task, variant, "dsr", epochs, seed) }
}

/// DSR learns on the real runtime: 50 epochs (204 800 env steps, about a minute) on
/// downstream slippery_push, the paper's setting (skills extracted on the unmodified task
/// meet a slipperier table), seeds 1 and 2. Measured (last five epochs' success minus the
/// first five's, Intel Xeon, AVX-512): +17.2 (seed 1) and +25.9 (seed 2)
/// points, mean +21.5. The test asserts a mean gain above +10 points.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dsr_improves_on_downstream_slippery_push_where_the_skills_fall_short() {
    let specs = vec![
        dsr_spec("dsrimprove", "slippery_push", "downstream", 50, 1).await,
        dsr_spec("dsrimprove", "slippery_push", "downstream", 50, 2).await,
    ];
    let server = TestServer::start("dsrimprove").await;
    let client = server.client().await;
    let runs = run_all(&client, specs).await;
    for (_, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_nothing_left(status);
    }
    assert_mean_gain("dsr on downstream slippery_push", &runs, 5, 0.10);
}

/// DSR on a source task, end to end: 30 epochs (122 880 env steps) of table_cleanup with
/// skills extracted from its own demonstrations, seeds 1 and 2. Measured (last five
/// epochs' success minus the first five's, Intel Xeon, AVX-512): +10.6 (seed 1) and +13.7
/// (seed 2) points, mean +12.2. The test asserts a mean gain above +8 points. Along the way (seed 1): every epoch is one
/// weight version with every step accounted for, α starts at ≈ 0 (every (s, z) is novel to
/// the untrained predictor) and rises as the predictor learns the visited pairs, both PPO
/// levels update, and the final checkpoint evaluates deterministically.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dsr_improves_success_on_a_source_task_over_its_starting_policy() {
    let specs =
        vec![dsr_spec("dsrlearn", "table_cleanup", "source", 30, 1).await, dsr_spec("dsrlearn", "table_cleanup", "source", 30, 2).await];
    let server = TestServer::start("dsrlearn").await;
    let client = server.client().await;
    let runs = run_all(&client, specs).await;
    for (_, status) in &runs {
        assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
        assert_eq!(status.processes.len(), 3, "one learner, two actors: {status:?}");
        assert_nothing_left(status);
    }
    let (epochs, status) = runs[0].clone();
    assert_eq!(epochs.len(), 30);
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
    assert!(alphas[29] > 0.3 && alphas[29] > alphas[1], "α rises as pairs are refined: {alphas:?}");
    let errors: Vec<f64> = epochs.iter().map(|e| e.scalars["rnd/error_p50"]).collect();
    assert!(errors[29] < 0.2 * errors[0], "the predictor learns the visited pairs: {errors:?}");
    // The hierarchical policy evaluates deterministically from its checkpoint: the same
    // checkpoint, seed and episode count give the same figures, bit for bit.
    let evaluate = |seed: u64| {
        let mut client = client.clone();
        let run_id = status.run_id.clone();
        async move {
            client
                .evaluate(praxis_proto::grpc::EvaluateRequest { run_id, episodes: 10, seed, ..Default::default() })
                .await
                .unwrap()
                .into_inner()
        }
    };
    let evaluation = evaluate(3).await;
    assert_eq!((evaluation.episodes, evaluation.epoch), (10, 30), "{evaluation:?}");
    let again = evaluate(3).await;
    let figures = |e: &praxis_proto::grpc::EvaluateResponse| (e.success_rate.to_bits(), e.mean_return.to_bits(), e.mean_length.to_bits());
    assert_eq!(figures(&again), figures(&evaluation), "{again:?} vs {evaluation:?}");
    // Episodes end at success or at table_cleanup's time limit, never past it.
    let limit = f64::from(praxis_proto::config::Task::TableCleanup.info().max_episode_steps);
    assert!(evaluation.mean_length > 0.0 && evaluation.mean_length <= limit, "{evaluation:?}");
    println!("deterministic evaluation: {evaluation:?}");
    assert_mean_gain("dsr on source table_cleanup", &runs, 5, 0.08);
}

/// The DSR paper's Fig. 8 end to end: `bench learn` trains DSR (α mid-range, so the
/// refinement acts) and evaluates its final checkpoint, `bench with-without` evaluates its final checkpoint on the same
/// episodes with and without the refinement, and `evaluate --without-refinement` says
/// which it played and refuses a policy without skills.
#[test]
fn with_without_plays_the_same_high_level_policy_with_and_without_its_refinement() {
    let skills = block_skills();
    let dir = std::env::temp_dir().join(format!("praxis-with-without-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (algo, sets) in [("dsr", &["--set", "dsr.rnd_c=0.4", "--set", "dsr.rnd_k=-10"][..]), ("ppo", &[])] {
        let learn = Command::new(PRAXIS)
            .args(["bench", "learn", "--task", "slippery_push", "--variant", "source", "--algos", algo, "--seeds", "1"])
            .args(["--first-seed", "201", "--budget", "2048", "--steps-per-epoch", "1024", "--actors", "1"])
            .args(sets)
            .args(["--skills", skills.to_str().unwrap(), "--out"])
            .arg(&dir)
            .output_within(COMMAND_TIMEOUT);
        assert!(learn.status.success(), "{algo}: {}", String::from_utf8_lossy(&learn.stderr));
    }
    // bench learn evaluated each run's final checkpoint (100 episodes by default).
    let bench: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("slippery_push-dsr-s201/bench.json")).unwrap()).unwrap();
    assert_eq!((bench["final_eval"]["episodes"].as_u64(), bench["final_eval"]["seed"].as_u64()), (Some(100), Some(1201)), "{bench}");
    // The paper's arm learned from the demonstrations and its own env steps, no expert.
    assert_eq!(bench["provenance"].as_str(), Some("skills from the block demonstrations (600 episodes)"), "{bench}");
    let table = std::fs::read_to_string(dir.join("slippery_push-source.md")).unwrap();
    assert!(table.contains("final by evaluation (100 episodes), per seed"), "{table}");
    let fig8 = dir.join("fig8");
    let with_without = |args: &[&str]| {
        Command::new(PRAXIS)
            .args(["bench", "with-without", "--tasks", "slippery_push"])
            .args(args)
            .arg("--from-runs")
            .arg(&dir)
            .arg("--out")
            .arg(&fig8)
            .output_within(COMMAND_TIMEOUT)
    };
    let out = with_without(&["--seeds", "1", "--first-seed", "201", "--episodes", "100"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let records = std::fs::read_to_string(fig8.join("with_without.jsonl")).unwrap();
    let record: serde_json::Value = serde_json::from_str(records.trim()).unwrap();
    assert_eq!((record["task"].as_str(), record["arm"].as_str(), record["seed"].as_u64()), (Some("slippery_push"), Some("dsr"), Some(201)));
    assert_eq!((record["epoch"].as_u64(), record["episodes"].as_u64()), (Some(2), Some(100)));
    // With is the final evaluation's episodes and policy, so its figure.
    assert_eq!(record["with"].as_f64(), bench["final_eval"]["success_rate"].as_f64(), "{record} against {bench}");
    let table = std::fs::read_to_string(fig8.join("with_without.md")).unwrap();
    assert!(table.lines().any(|l| l.starts_with("| slippery_push | dsr |")), "{table}");
    // The same policy's evaluation, each way: one line says it played unrefined.
    let run = dir.join("slippery_push-dsr-s201");
    let evaluate = |extra: &[&str]| {
        let out = Command::new(PRAXIS).arg("evaluate").arg(&run).args(["--episodes", "5"]).args(extra).output_within(COMMAND_TIMEOUT);
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let ((ok_with, with, _), (ok_without, without, _)) = (evaluate(&[]), evaluate(&["--without-refinement"]));
    assert!(ok_with && ok_without && !with.contains("\"refined\"") && without.contains("\"refined\":false"), "{with}\n{without}");
    // The refinement acts (α mid-range): the same episodes end otherwise without it.
    let figures = |line: &str| {
        let json: serde_json::Value = serde_json::from_str(line.lines().last().unwrap()).unwrap();
        (json["success_rate"].as_f64(), json["mean_length"].as_f64())
    };
    assert_ne!(figures(&with), figures(&without), "{with}\n{without}");
    let out = Command::new(PRAXIS)
        .arg("evaluate")
        .arg(dir.join("slippery_push-ppo-s201"))
        .arg("--without-refinement")
        .output_within(COMMAND_TIMEOUT);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("only a skill-based policy with a residual refinement"), "{stderr}");
    let partial = with_without(&["--seeds", "2", "--first-seed", "201"]);
    // A seed not run yet is named, and the others are still evaluated.
    assert!(partial.status.success(), "{}", String::from_utf8_lossy(&partial.stderr));
    let table = std::fs::read_to_string(fig8.join("with_without.md")).unwrap();
    assert!(table.contains("not run: dsr seed 202 on slippery_push (no completed run slippery_push-dsr-s202)"), "{table}");
    let missing = with_without(&["--seeds", "1", "--first-seed", "301"]);
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(!missing.status.success() && stderr.contains("no completed run to evaluate"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
