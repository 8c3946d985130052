//! Tests of the learning benchmark: arms, reuse of completed runs, tables from records.

use super::*;

#[test]
fn all_names_every_task_with_demonstrations_and_every_algo() {
    let tasks = resolve_tasks(&["all".into()], Variant::Downstream).unwrap();
    assert_eq!(tasks, [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack, Task::ComplexHook]);
    let tasks = resolve_tasks(&["table_cleanup".into(), "all".into()], Variant::Downstream).unwrap();
    assert_eq!(tasks.len(), 4, "no task twice: {tasks:?}");
    assert!(resolve_tasks(&["kitchen".into()], Variant::Downstream).unwrap_err().to_string().contains("or all"));
    let arms = resolve_arms(&["all".into(), "dsr".into(), "dsr_h5".into()]).unwrap();
    let labels: Vec<&str> = arms.iter().map(|a| a.label.as_str()).collect();
    let mut want: Vec<&str> = Algo::ALL.iter().map(|a| a.name()).collect();
    want.push("dsr_h5");
    assert_eq!(labels, want);
    for off_policy in ["sac", "spirl_sac", "skill_critic"] {
        assert!(labels.contains(&off_policy), "{off_policy} is an arm of --algos all");
    }
}

/// `bench table` recomputes the summary from run records alone: two seeds of ppo at
/// 25 % and 75 % give 50.0 ± 25.0 % with one seed reaching 50 %, and a folder whose
/// records disagree on the budget is refused naming both.
#[test]
fn the_table_of_a_folder_is_recomputed_from_its_run_records_alone() {
    let dir = std::env::temp_dir().join(format!("praxis-bench-table-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let write_run = |seed: u64, success: f64, epochs: u32| {
        let spec = RunSpec {
            task: "slippery_push".into(),
            variant: "downstream".into(),
            algo: "ppo".into(),
            epochs,
            seed: Some(seed),
            ..Default::default()
        };
        let run = dir.join(format!("slippery_push-ppo-s{seed}"));
        std::fs::create_dir_all(&run).unwrap();
        let config = praxis_coordinator::spec::resolve(&spec, Path::new("runs")).unwrap();
        std::fs::write(run.join("config.toml"), config.to_toml()).unwrap();
        let mut csv = praxis_proto::metrics::MetricsCsv::new(run.join("metrics.csv"));
        for epoch in 1..=epochs {
            let report = praxis_proto::report::EpochReport {
                epoch,
                total_env_steps: 4096 * u64::from(epoch),
                success_rate: success,
                ..Default::default()
            };
            csv.append(&report).unwrap();
        }
        std::fs::write(run.join("bench.json"), serde_json::to_string(&Completed::of(&spec, 1.5, &dir).unwrap()).unwrap()).unwrap();
    };
    write_run(1, 0.25, 2);
    write_run(2, 0.75, 2);
    table(TableArgs { folder: dir.clone(), out: None }).unwrap();
    let summary = std::fs::read_to_string(dir.join("summary-downstream.md")).unwrap();
    assert!(summary.contains("| slippery_push | ppo | 50.0 ± 25.0 % | 4096 (1 of 2) |"), "{summary}");
    let task_table = || std::fs::read_to_string(dir.join("slippery_push-downstream.md")).unwrap();
    assert!(!task_table().contains("by evaluation"), "no run was evaluated: no column");
    // One run's final evaluation: a column, with the other seed's cell empty.
    let bench = dir.join("slippery_push-ppo-s2/bench.json");
    let mut completed: Completed = serde_json::from_str(&std::fs::read_to_string(&bench).unwrap()).unwrap();
    completed.final_eval = Some(FinalEval { epoch: 2, episodes: 100, seed: 1002, success_rate: 0.62, mean_return: 0.62 });
    std::fs::write(&bench, serde_json::to_string(&completed).unwrap()).unwrap();
    table(TableArgs { folder: dir.clone(), out: None }).unwrap();
    let text = task_table();
    assert!(text.contains("| final, per seed | final by evaluation (100 episodes), per seed |"), "{text}");
    assert!(text.contains("| 25.0 / 75.0 | 62.0 ± 0.0: — / 62.0 |"), "{text}");
    assert!(summary.contains("2 seeds (1–2), 8192 env steps per run"), "{summary}");
    assert!(dir.join("slippery_push-downstream.svg").is_file() && dir.join("slippery_push-downstream.md").is_file());
    write_run(3, 0.5, 3);
    let error = table(TableArgs { folder: dir.clone(), out: None }).unwrap_err().to_string();
    assert!(error.contains("3 × 4096") && error.contains("2 × 4096"), "{error}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A run is reused only when bench.json names exactly its spec (but for where it ran)
/// and skills of the same bytes, its config.toml is what that spec resolves to today
/// and metrics.csv holds every epoch; anything else runs again. Where the folder and the
/// skills file lie does not matter.
#[test]
fn completed_runs_are_reused_only_for_the_same_spec_skills_and_resolved_configuration_and_every_epoch_wherever_they_lie() {
    let dir = std::env::temp_dir().join(format!("praxis-bench-reuse-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec = RunSpec { task: "slippery_push".into(), algo: "ppo".into(), epochs: 2, seed: Some(1), ..Default::default() };
    assert!(completed_run(&dir, &spec).is_none(), "no bench.json");
    let config = praxis_coordinator::spec::resolve(&spec, Path::new("runs")).unwrap();
    std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
    let mut csv = praxis_proto::metrics::MetricsCsv::new(dir.join("metrics.csv"));
    for epoch in 1..=2u32 {
        let report = praxis_proto::report::EpochReport {
            epoch,
            total_env_steps: 4096 * u64::from(epoch),
            success_rate: 0.25 * f64::from(epoch),
            scalars: [("charts/sps".to_string(), 1.5)].into(),
            ..Default::default()
        };
        csv.append(&report).unwrap();
        if epoch == 1 {
            let completed = Completed::of(&spec, 12.0, &dir).unwrap();
            std::fs::write(dir.join("bench.json"), serde_json::to_string(&completed).unwrap()).unwrap();
            assert!(completed_run(&dir, &spec).is_none(), "one epoch of two");
        }
    }
    let (epochs, wall) = completed_run(&dir, &spec).expect("the completed run");
    assert_eq!((epochs.len(), epochs[1].success_rate, epochs[1].total_env_steps, wall), (2, 0.5, 8192, 12.0));
    assert_eq!(steps_to_half(&epochs, Axis::SuccessRate), Some(8192));
    // The same spec, run when a built-in default was another: run again.
    let mut then = config.clone();
    then.ppo.learning_rate *= 2.0;
    std::fs::write(dir.join("config.toml"), then.to_toml()).unwrap();
    assert!(completed_run(&dir, &spec).is_none(), "another resolved configuration");
    std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
    assert!(completed_run(&dir, &spec).is_some(), "the configuration of today again");
    let other = RunSpec { seed: Some(2), ..spec.clone() };
    assert!(completed_run(&dir, &other).is_none(), "another seed");
    let other = RunSpec { dsr: Some(DsrOverrides { rnd_c: Some(0.03), ..Default::default() }), ..spec.clone() };
    assert!(completed_run(&dir, &other).is_none(), "another override");

    // Moved to another folder (committed, or copied to another machine): reused there.
    let moved = dir.join("moved");
    std::fs::create_dir_all(&moved).unwrap();
    for file in ["bench.json", "config.toml", "metrics.csv"] {
        std::fs::copy(dir.join(file), moved.join(file)).unwrap();
    }
    let there = RunSpec { run_dir: "moved".into(), ..spec.clone() };
    assert!(completed_run(&moved, &there).is_some(), "the same run in another folder");

    // Skills are matched by their bytes, not by where the file lies (a run of an algo
    // that takes a skills file: ppo_bc).
    let (here, elsewhere, other_bytes) = (dir.join("a.bin"), moved.join("b.bin"), moved.join("c.bin"));
    let (skills, other) = (tiny_skills(1), tiny_skills(2));
    assert_ne!(skills, other);
    std::fs::write(&here, &skills).unwrap();
    std::fs::write(&elsewhere, &skills).unwrap();
    std::fs::write(&other_bytes, &other).unwrap();
    let bc = RunSpec { algo: "ppo_bc".into(), ..spec.clone() };
    let with = |path: &Path| RunSpec { skills: path.display().to_string(), ..bc.clone() };
    let completed = Completed::of(&with(&here), 12.0, &dir).unwrap();
    std::fs::write(dir.join("bench.json"), serde_json::to_string(&completed).unwrap()).unwrap();
    let resolved = praxis_coordinator::spec::resolve(&with(&here), Path::new("runs")).unwrap();
    std::fs::write(dir.join("config.toml"), resolved.to_toml()).unwrap();
    assert!(completed_run(&dir, &with(&here)).is_some(), "the same skills file");
    assert!(completed_run(&dir, &with(&elsewhere)).is_some(), "the same skills, cached elsewhere");
    assert!(completed_run(&dir, &with(&other_bytes)).is_none(), "other skills under another name");
    std::fs::write(&here, &other).unwrap();
    assert!(completed_run(&dir, &with(&here)).is_none(), "other skills under the same name");
    assert!(completed_run(&dir, &bc).is_none(), "no skills where the run had some");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Pretraining is a function of its demonstrations and seed down to the byte (parameter
/// ids included), so the skills CRC-32 a run record keeps names their content and a
/// benchmark folder's runs are reused on another machine of the same numeric identity.
#[test]
fn the_same_demonstrations_and_seed_give_the_same_skills_file_bytes() {
    assert!(tiny_skills(5) == tiny_skills(5), "two pretrainings of one seed differ");
    assert!(tiny_skills(5) != tiny_skills(6));
}

/// A skills file of a few random 25-dimensional demonstrations of slippery_push, drawn
/// from `seed`.
fn tiny_skills(seed: u64) -> Vec<u8> {
    use praxis_learner::skills::{Demos, PretrainConfig, pretrain};
    let mut rng = praxis_policy::rng::Rng::new(seed);
    let (mut obs, mut actions, mut ends) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..20 {
        for _ in 0..12 {
            obs.extend((0..25).map(|_| rng.normal() as f32));
            actions.extend((0..4).map(|_| rng.range(-1.0, 1.0) as f32));
        }
        ends.push(obs.len() as i64 / 25);
    }
    let tasks = vec![0; ends.len()];
    let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 25, act_dim: 4 };
    let config = PretrainConfig { steps: 2, bc_steps: 1, hidden: 8, encoder_hidden: 8, batch: 4, seed, ..Default::default() };
    pretrain(&demos, &["slippery_push".into()], "block", 1, &config, None, &mut |_, _, _, _| {}).unwrap().file
}

#[test]
fn progress_shows_a_bar_and_an_eta_from_the_runs_that_ran() {
    let line = progress_line(3, 12, "pyramid_stack dsr seed 1", 125.0, &[40.0, 60.0]);
    assert!(line.starts_with("[#######-----------------------] 3/12 pyramid_stack dsr seed 1"), "{line}");
    assert!(line.contains("elapsed 0:02:05") && line.contains("ETA 0:07:30"), "{line}");
    assert!(progress_line(0, 4, "x", 0.0, &[]).contains("ETA after the first run"));
}

#[test]
fn arms_parse_algos_aliases_and_their_own_overrides() {
    let arm: Arm = "hippo_fixed_p".parse().unwrap();
    assert_eq!((arm.algo, arm.sets.as_slice()), (Algo::Hippo, ["hippo.random_period=false".to_string()].as_slice()));
    let arm: Arm = "hippo+hippo.latents=0+hippo.clip=0.2".parse().unwrap();
    assert_eq!(arm.sets, ["hippo.latents=0", "hippo.clip=0.2"]);
    assert!(arm.needs_skills(&[]).unwrap());
    assert!(!"hippo".parse::<Arm>().unwrap().needs_skills(&[]).unwrap());
    assert!("dsr".parse::<Arm>().unwrap().needs_skills(&[]).unwrap());
    let spec = arm.spec(&["epochs=3".into()]).unwrap();
    assert_eq!((spec.algo.as_str(), spec.epochs, spec.hippo.unwrap().clip), ("hippo", 3, Some(0.2)));
    assert!("td3".parse::<Arm>().unwrap_err().contains("hippo_fixed_p"));
    assert!("hippo+latents".parse::<Arm>().unwrap_err().contains("key=value"));
    assert_eq!(run_name("hippo+hippo.latents=0"), "hippo-hippo-latents-0");
    // <algo>_h<N>: one-resolution skills of horizon N; the multi-resolution algos take
    // their own default horizons.
    let arm: Arm = "dsr_h5+dsr.rnd_c=0.03".parse().unwrap();
    assert_eq!(
        (arm.algo, arm.horizons.clone(), arm.sets.as_slice()),
        (Algo::Dsr, Some(vec![5]), ["dsr.rnd_c=0.03".to_string()].as_slice())
    );
    assert_eq!("multires".parse::<Arm>().unwrap().horizons, None);
    assert_eq!(crate::pretrain::default_horizons(Algo::MultiresDsr), [5, 10, 20]);
    assert_eq!(crate::pretrain::default_horizons(Algo::Dsr), [10]);
    for bad in ["multires_h5", "ppo_h5", "dsr_h0"] {
        assert!(bad.parse::<Arm>().unwrap_err().contains("_h<N>"), "{bad}");
    }
    // The paper's arms make their skills from the demonstrations alone; the skills' DAgger
    // is an arm of its own, named by it.
    assert_eq!("dsr".parse::<Arm>().unwrap().skill_dagger_rounds, 0);
    let arm: Arm = "reskill_skill_dagger+dsr.reskill_c=0".parse().unwrap();
    assert_eq!(
        (arm.label.as_str(), arm.algo, arm.skill_dagger_rounds, arm.horizons.clone()),
        ("reskill_skill_dagger+dsr.reskill_c=0", Algo::Reskill, crate::pretrain::LABELLED_SKILL_DAGGER_ROUNDS, None)
    );
    for bad in ["ppo_skill_dagger", "multires_dsr_skill_dagger", "hippo_skill_dagger"] {
        assert!(bad.parse::<Arm>().unwrap_err().contains("_skill_dagger takes a one-resolution skill algo"), "{bad}");
    }
}

/// `@<spec file>`: the file's algo and settings, named by its stem, under `--set` and the
/// arm's own overrides; a missing file or a bad override is refused, naming it.
#[test]
fn an_arm_of_a_spec_file_runs_the_files_settings_named_by_its_stem() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/specs/hippo_gather");
    let file = root.join("ppo_action_repeat.toml");
    let arm: Arm = format!("@{}+ppo.clip=0.2", file.display()).parse().unwrap();
    assert_eq!((arm.label.as_str(), arm.algo, arm.file.as_deref()), ("ppo_action_repeat+ppo.clip=0.2", Algo::Ppo, Some(file.as_path())));
    let spec = arm.spec(&["epochs=3".into()]).unwrap();
    let ppo = spec.ppo.unwrap();
    assert_eq!((spec.task.as_str(), spec.epochs, ppo.learning_rate, ppo.clip), ("snake_gather", 3, Some(0.003), Some(0.2)));
    assert_eq!(spec.env.and_then(|e| e.action_repeat), Some(10), "the file's [env]");
    let hippo: Arm = format!("@{}", root.join("hippo_fixed_p.toml").display()).parse().unwrap();
    assert_eq!((hippo.label.as_str(), hippo.algo), ("hippo_fixed_p", Algo::Hippo));
    assert!(!hippo.needs_skills(&[]).unwrap(), "HiPPO from scratch");
    assert!("@no/such/spec.toml".parse::<Arm>().unwrap_err().contains("no/such/spec.toml"));
    // Runs are named by label: the built-in ppo and the file's ppo cannot share one.
    let both = resolve_arms(&["ppo".into(), format!("@{}", root.join("ppo.toml").display())]).unwrap_err().to_string();
    assert!(both.contains("two arms named \"ppo\""), "{both}");
    assert_eq!(resolve_arms(&["ppo".into(), "ppo".into()]).unwrap().len(), 1, "the same arm twice is one arm");
    assert!(format!("@{}+clip", file.display()).parse::<Arm>().unwrap_err().contains("key=value"));
}

/// Every cell of README.md's summary table is recomputed from the committed run records of
/// the reporting folder by `praxis bench table` (into a scratch folder) and matches.
#[test]
fn the_readme_summary_is_the_grid_bench_table_recomputes_from_the_committed_records() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("praxis-readme-grid-{}", std::process::id()));
    table::table(table::TableArgs { folder: root.join("docs/results/fresh"), out: Some(out.clone()) }).unwrap();
    let summary = std::fs::read_to_string(out.join("summary-downstream.md")).unwrap();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    // The line of README.md above the summary table it shows.
    let mark = "<!-- praxis bench table docs/results/fresh: the grid of its summary-downstream.md -->";
    let recomputed = table::table_after(&summary, table::GRID_HEADING);
    assert!(recomputed.len() > 2, "{summary}");
    assert_eq!(table::table_after(&readme, mark), recomputed, "README.md's summary against `praxis bench table docs/results/fresh`");
    let committed = std::fs::read_to_string(root.join("docs/results/fresh/summary-downstream.md")).unwrap();
    assert_eq!(table::table_after(&committed, table::GRID_HEADING), recomputed, "the committed summary-downstream.md is stale");
    std::fs::remove_dir_all(&out).unwrap();
}

/// A record's commit is `+dirty` for a changed tracked file outside the benchmark's folder
/// only: the benchmark rewriting its own records there says nothing of the code.
#[test]
fn the_commit_is_dirty_only_for_changes_outside_the_benchmark_folder() {
    let repo = std::env::temp_dir().join(format!("praxis-bench-commit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&repo);
    std::fs::create_dir_all(repo.join("out/run")).unwrap();
    let git = |args: &[&str]| {
        assert!(std::process::Command::new("git").current_dir(&repo).args(args).output().unwrap().status.success(), "git {args:?}")
    };
    git(&["init", "-q"]);
    std::fs::write(repo.join("code.rs"), "a").unwrap();
    std::fs::write(repo.join("out/run/bench.json"), "a").unwrap();
    git(&["add", "."]);
    git(&["-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "m"]);
    let head = commit_in(&repo, &repo.join("out")).unwrap();
    assert!(!head.ends_with("+dirty") && head.len() == 12, "{head}");
    std::fs::write(repo.join("out/run/bench.json"), "b").unwrap();
    assert_eq!(commit_in(&repo, &repo.join("out")).unwrap(), head, "a record rewritten in the folder");
    assert_eq!(commit_in(&repo, Path::new("/nonexistent-elsewhere")).unwrap(), format!("{head}+dirty"), "a folder outside the checkout");
    std::fs::write(repo.join("code.rs"), "b").unwrap();
    assert_eq!(commit_in(&repo, &repo.join("out")).unwrap(), format!("{head}+dirty"));
    std::fs::remove_dir_all(&repo).unwrap();
}

/// A task's table names the commits of its own runs; the summary names every task's.
#[test]
fn a_tasks_table_names_only_the_commits_its_runs_ran_at() {
    let mut outcome = Outcome::new(1, Instant::now(), Path::new("."));
    let record =
        |commit: &str| Recorded { machine: "m".into(), provenance: "p".into(), commit: commit.into(), config: None, final_eval: None };
    outcome.add(Task::SlipperyPush, "dsr", Vec::new(), 1.0, record("aaa"));
    outcome.add(Task::SlipperyPush, "ppo", Vec::new(), 1.0, record("bbb"));
    outcome.add(Task::TableCleanup, "dsr", Vec::new(), 1.0, record("ccc"));
    assert_eq!(joined(&outcome.commits, Some(Task::SlipperyPush), ", "), "aaa, bbb");
    assert_eq!(joined(&outcome.commits, Some(Task::TableCleanup), ", "), "ccc");
    assert_eq!(joined(&outcome.commits, None, ", "), "aaa, bbb, ccc");
    assert_eq!(joined(&outcome.machines, None, "; "), "m");
}

#[test]
fn an_arm_with_action_repeat_is_reported_in_simulator_steps() {
    let epoch = |n: u64| EpochMetrics { epoch: n as u32, env_steps: 1000, total_env_steps: 1000 * n, ..Default::default() };
    let run = in_simulator_steps(vec![epoch(1), epoch(2)], 10);
    assert_eq!(run.iter().map(|e| (e.env_steps, e.total_env_steps)).collect::<Vec<_>>(), [(10_000, 10_000), (10_000, 20_000)]);
    assert_eq!(in_simulator_steps(vec![epoch(3)], 1)[0].total_env_steps, 3000);
    // Its arm spec carries the repeat, which the benchmark divides the epoch's steps by.
    let arm: Arm = "ppo+env.action_repeat=10".parse().unwrap();
    assert_eq!(arm.spec(&[]).unwrap().env.and_then(|e| e.action_repeat), Some(10));
}

/// A run's provenance names how many episodes its skills came from, read from the
/// manifest of the dataset beside them in the cache; a file outside a cache names none.
#[test]
fn provenance_names_the_datasets_episodes_from_its_manifest() {
    use praxis_proto::skills::{SKILLS_FORMAT, SkillsFile, SkillsMeta, SkillsValidation};
    let cache = std::env::temp_dir().join(format!("praxis-provenance-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let meta = SkillsMeta {
        format: SKILLS_FORMAT.into(),
        dataset: "block".into(),
        dataset_crc32: 4242,
        obs_dim: 25,
        act_dim: 4,
        horizon: 10,
        latent_dim: 4,
        hidden: 128,
        encoder_hidden: 128,
        tasks: vec!["slippery_push".into()],
        train_steps: 1,
        beta: 1e-4,
        validation: SkillsValidation::default(),
        horizons: Vec::new(),
        resolutions: Vec::new(),
        skill_dagger_episodes: 0,
        bc_dagger_episodes: 0,
    };
    let skills = cache.join("skills/block-1/skills.bin");
    std::fs::create_dir_all(skills.parent().unwrap()).unwrap();
    std::fs::write(&skills, SkillsFile::encode(&meta, &[("decoder", b"weights")])).unwrap();
    for (dir, crc, episodes) in [("block-600-1-a", 7, 600), ("block-40000-1-b", 4242, 40_000)] {
        std::fs::create_dir_all(cache.join("datasets").join(dir)).unwrap();
        let manifest = serde_json::json!({"data_crc32": crc, "episodes": episodes});
        std::fs::write(cache.join("datasets").join(dir).join("manifest.json"), manifest.to_string()).unwrap();
    }
    let spec = |path: &Path| RunSpec { algo: "dsr".into(), skills: path.display().to_string(), ..Default::default() };
    assert_eq!(provenance(&spec(&skills)).unwrap(), "skills from the block demonstrations (40000 episodes)");
    let elsewhere = cache.join("skills.bin");
    std::fs::copy(&skills, &elsewhere).unwrap();
    assert_eq!(provenance(&spec(&elsewhere)).unwrap(), "skills from the block demonstrations");
    std::fs::remove_dir_all(&cache).unwrap();
}
