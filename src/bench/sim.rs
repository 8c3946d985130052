//! `praxis bench sim`: env steps/s per core of each manipulation task, physics alone and
//! with the batched inference of a real first-version DSR policy, and of the Gather robots'
//! physics and sensing.

use super::*;

/// The policy an actor of a `dsr` run of `kind` runs at its first version: the real
/// learner builds it from a real skills file (made or reused by `praxis pretrain`'s cache)
/// and it is loaded from the weight blob exactly as an actor loads it.
fn dsr_actor_policy(
    kind: praxis_proto::config::Task,
    variant: praxis_proto::config::Variant,
) -> anyhow::Result<(praxis_policy::hier::HierActor, praxis_policy::norm::ObsNormaliser, usize)> {
    use praxis_learner::algo::Algorithm;
    let skills = crate::pretrain::skills_for(kind, None, praxis_proto::registry::MAIN_JOB.algo)?;
    let file = praxis_proto::skills::SkillsFile::read(std::path::Path::new(&skills)).map_err(anyhow::Error::msg)?;
    // Resolved from a spec, as a run's configuration is.
    let spec = praxis_proto::grpc::RunSpec {
        run_id: "bench-sim".into(),
        task: kind.to_string(),
        variant: variant.to_string(),
        algo: praxis_proto::registry::MAIN_JOB.algo.to_string(),
        actors: 1,
        envs_per_actor: 1,
        epochs: 1,
        steps_per_epoch: 4096,
        seed: Some(1),
        skills,
        learner_threads: 1,
        ..Default::default()
    };
    let config =
        praxis_coordinator::spec::resolve(&spec, &std::env::temp_dir().join("praxis-bench-sim")).map_err(|e| anyhow::anyhow!("{e}"))?;
    let learner =
        praxis_learner::algo::skill::SkillLearner::new(&config, &burn::tensor::Device::flex().autodiff()).map_err(anyhow::Error::msg)?;
    let sections = learner.sections(0)?;
    let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    let blob = praxis_proto::weights::encode_blob(&refs);
    let blob = praxis_proto::weights::Blob::parse(&blob).map_err(|e| anyhow::anyhow!("{e}"))?;
    let normaliser =
        praxis_policy::norm::ObsNormaliser::from_bytes(blob.section("obs_norm")?, kind.info().obs_dim).map_err(anyhow::Error::msg)?;
    let actor = praxis_policy::hier::HierActor::from_blob(&blob, kind.info().obs_dim, 4).map_err(anyhow::Error::msg)?;
    Ok((actor, normaliser, file.meta.horizon))
}

/// µs per env step of `steps` random-action steps of `env`, physics only.
fn step_us(env: &mut praxis_actor::tasks::ManipulationEnv, steps: usize) -> anyhow::Result<f64> {
    use praxis_actor::env::Env;
    let mut rng = praxis_policy::rng::Rng::new(7);
    let mut obs = vec![0.0; env.task.info().obs_dim];
    env.reset(&mut obs);
    let started = Instant::now();
    for _ in 0..steps {
        let action: [f32; 4] = std::array::from_fn(|_| rng.range(-1.0, 1.0) as f32);
        let outcome = env.step_physics(&action)?;
        if outcome.ended() {
            env.reset(&mut obs);
        }
    }
    Ok(started.elapsed().as_secs_f64() * 1e6 / steps as f64)
}

pub(super) fn sim(
    task: Option<praxis_proto::config::Task>,
    variant: praxis_proto::config::Variant,
    steps: usize,
    against_mujoco: bool,
) -> anyhow::Result<()> {
    use praxis_actor::env::Env;
    use praxis_actor::tasks::ManipulationEnv;
    use praxis_proto::config::Task::{AntGather, SnakeGather};
    let gathers: Vec<praxis_proto::config::Task> = match task {
        None => vec![SnakeGather, AntGather],
        Some(task) if task.info().reward == praxis_proto::registry::Reward::Gather => vec![task],
        Some(_) => Vec::new(),
    };
    let kinds: Vec<praxis_proto::config::Task> = match task {
        Some(task) if gathers.contains(&task) => Vec::new(),
        Some(task) if !praxis_actor::tasks::is_manipulation(task) => {
            anyhow::bail!("--task {task}: neither a manipulation task nor a Gather task")
        }
        Some(task) => vec![task],
        None => praxis_actor::tasks::manipulation_tasks(),
    };
    let machine = crate::machine::machine();
    println!("praxis bench sim ({}) on one core of {}, {} steps per figure", variant.name(), machine["cpu"].as_str().unwrap_or(""), steps);
    println!("{:<14} {:<14} {:>12} {:>11} {:>9} {:>12}", "task", "mode", "steps/s", "physics µs", "obs µs", "inference µs");
    for kind in kinds {
        // Physics alone (random actions, fastest of 3), and the observation on its own
        // (fastest of 3 runs of the same count): the observation costs well under the noise
        // of a physics measurement, so "physics + obs" is their sum, never a noisy
        // difference of two runs (which once made it faster than physics alone).
        let mut env = ManipulationEnv::new(kind, variant, 1).map_err(anyhow::Error::msg)?;
        let (mut physics_us, mut obs_us) = (f64::INFINITY, f64::INFINITY);
        let mut obs = vec![0.0; kind.info().obs_dim];
        for _ in 0..3 {
            physics_us = physics_us.min(step_us(&mut env, steps / 3)?);
            let started = Instant::now();
            for _ in 0..steps / 3 {
                env.observe(std::hint::black_box(&mut obs));
            }
            obs_us = obs_us.min(started.elapsed().as_secs_f64() * 1e6 / (steps / 3) as f64);
        }
        let report = |mode: String, per_step_us: f64, physics: f64, obs_us: f64, inference: f64| {
            println!("{:<14} {:<14} {:>12.0} {:>11.1} {:>9.2} {:>12.1}", kind.name(), mode, 1e6 / per_step_us, physics, obs_us, inference);
            println!(
                "{}",
                json!({"bench": "sim", "task": kind.name(), "variant": variant.name(), "mode": mode, "steps_per_s": 1e6 / per_step_us,
                       "physics_us": physics, "obs_us": obs_us, "inference_us": inference, "machine": machine})
            );
        };
        report("physics".into(), physics_us, physics_us, 0.0, 0.0);
        report("physics_obs".into(), physics_us + obs_us, physics_us, obs_us, 0.0);
        let (policy, normaliser, horizon) = dsr_actor_policy(kind, variant)?;
        let (od, ad, latent) = (kind.info().obs_dim, 4, policy.spec.latent);
        for k in [1usize, 8, 16, 64] {
            let mut envs: Vec<ManipulationEnv> = (0..k)
                .map(|i| ManipulationEnv::new(kind, variant, 100 + i as u64))
                .collect::<Result<_, _>>()
                .map_err(anyhow::Error::msg)?;
            let mut raw = vec![0.0f32; k * od];
            for (i, env) in envs.iter_mut().enumerate() {
                env.reset(&mut raw[i * od..(i + 1) * od]);
            }
            let mut noise = praxis_policy::rng::Rng::new(11);
            let mut z = vec![0.0f32; k * latent];
            let rounds = (steps / k).max(20);
            let (mut inference, mut stepping) = (Duration::ZERO, Duration::ZERO);
            let started = Instant::now();
            for round in 0..rounds {
                // What an actor does per lockstep step: normalise, a new skill for every env
                // at the start of its segment (here all at once, every H steps), one batched
                // forward of each network, then step every env.
                let t = Instant::now();
                let mut batch = raw.clone();
                normaliser.apply(&mut batch);
                if round % horizon == 0 {
                    z = policy.sample_skills(&batch, &mut noise).0;
                }
                let actions = policy.step(&batch, &z, &mut noise).env_actions;
                inference += t.elapsed();
                let t = Instant::now();
                for (i, env) in envs.iter_mut().enumerate() {
                    let obs = &mut raw[i * od..(i + 1) * od];
                    let outcome = env.step(&actions[i * ad..(i + 1) * ad], obs)?;
                    if outcome.ended() {
                        env.reset(obs);
                    }
                }
                stepping += t.elapsed();
            }
            // Per env step, measured in this loop: the envs' steps under the policy's actions
            // (its contacts cost more physics than random actions do), split into physics and
            // the observation measured above, and the inference; the row's steps/s is the
            // loop's whole wall time.
            let total = (rounds * k) as f64;
            let per_step = started.elapsed().as_secs_f64() * 1e6 / total;
            let inference_us = inference.as_secs_f64() * 1e6 / total;
            let env_us = stepping.as_secs_f64() * 1e6 / total;
            report(format!("inference_k{k}"), per_step, (env_us - obs_us).max(0.0), obs_us, inference_us);
        }
    }
    gather_sims(&gathers, steps, &machine, against_mujoco)
}

/// The Gather robots' part of `sim`: each robot's step cost, and with `against_mujoco` its
/// drives here and in MuJoCo side by side.
fn gather_sims(
    gathers: &[praxis_proto::config::Task],
    steps: usize,
    machine: &serde_json::Value,
    against_mujoco: bool,
) -> anyhow::Result<()> {
    struct Robot<'a>(usize, &'a serde_json::Value, bool);
    impl praxis_actor::locomotion::RobotVisitor for Robot<'_> {
        type Out = anyhow::Result<Vec<serde_json::Value>>;
        fn visit<R: praxis_actor::locomotion::Robot>(self) -> Self::Out {
            let Robot(steps, machine, against_mujoco) = self;
            gather_sim::<R>(steps, machine)?;
            if against_mujoco { robot_drives::<R>() } else { Ok(Vec::new()) }
        }
    }
    let mut drives = Vec::new();
    for &task in gathers {
        drives.extend(praxis_actor::locomotion::with_robot(task, Robot(steps, machine, against_mujoco)).context("a Gather task")??);
    }
    if against_mujoco && !gathers.is_empty() {
        let robots: Vec<&str> = gathers.iter().map(|t| t.name()).collect();
        drives.extend(mujoco_drives(&robots)?);
        print_drives(&drives);
    }
    Ok(())
}

/// Random-action episodes per robot and their length, here and in MuJoCo.
const RANDOM_EPISODES: u64 = 8;
const RANDOM_STEPS: usize = 2000;

/// A Gather robot driven from its model's initial pose without noise, as
/// `bench/mujoco_robots.py` drives MuJoCo's: its open-loop gait for `R::GAIT_STEPS`, random
/// actions, and rest. One JSON object per drive, in the script's fields.
fn robot_drives<R: praxis_actor::locomotion::Robot>() -> anyhow::Result<Vec<serde_json::Value>> {
    let gait_steps = R::GAIT_STEPS;
    use praxis_actor::locomotion::gather_env;
    let env = gather_env::<R>(R::TASK, &praxis_proto::config::EnvConfig::default(), 1).context("a Gather task")?;
    let physics = *env.physics();
    // (displacement, final torso height, fell, µs per env step); a fall ends the drive.
    let drive = |actions: &mut dyn FnMut(u32) -> Vec<f32>, steps: u32| -> anyhow::Result<([f64; 2], f64, bool, f64)> {
        let mut robot = R::initial(&physics);
        let start = robot.com_xy();
        let began = Instant::now();
        let (mut taken, mut fell) = (0u32, false);
        for t in 0..steps {
            robot.step(&actions(t))?;
            taken += 1;
            if robot.fallen() {
                fell = true;
                break;
            }
        }
        let us = began.elapsed().as_secs_f64() * 1e6 / f64::from(taken.max(1));
        let end = robot.com_xy();
        Ok(([end[0] - start[0], end[1] - start[1]], robot.torso_height(), fell, us))
    };
    let task = R::TASK.name();
    let mut rows = Vec::new();
    let (d, height, fell, us) = drive(&mut |t| R::gait(t), gait_steps)?;
    rows.push(json!({"simulator": "praxis", "task": task, "drive": "gait", "steps": gait_steps, "dx": d[0], "dy": d[1],
                     "height": height, "fell": fell, "us_per_step": us}));
    let (mut nets, mut falls, mut times) = (Vec::new(), 0u32, Vec::new());
    for seed in 0..RANDOM_EPISODES {
        let mut rng = praxis_policy::rng::Rng::new(seed);
        let (d, _, fell, us) = drive(&mut |_| (0..R::ACT_DIM).map(|_| rng.range(-1.0, 1.0) as f32).collect(), RANDOM_STEPS as u32)?;
        nets.push((d[0] * d[0] + d[1] * d[1]).sqrt());
        falls += u32::from(fell);
        times.push(us);
    }
    times.sort_by(f64::total_cmp);
    let mean = nets.iter().sum::<f64>() / nets.len() as f64;
    let (min, max) = nets.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    rows.push(json!({"simulator": "praxis", "task": task, "drive": "random", "steps": RANDOM_STEPS, "episodes": RANDOM_EPISODES,
                     "net_m_mean": mean, "net_m_min": min, "net_m_max": max, "fell": falls, "us_per_step": times[times.len() / 2]}));
    let (d, height, fell, us) = drive(&mut |_| vec![0.0; R::ACT_DIM], 10_000)?;
    rows.push(json!({"simulator": "praxis", "task": task, "drive": "rest", "steps": 10_000, "dx": d[0], "dy": d[1],
                     "height": height, "fell": fell, "us_per_step": us}));
    Ok(rows)
}

/// `bench/mujoco_robots.py`'s drives of `robots` (task names) in MuJoCo.
fn mujoco_drives(robots: &[&str]) -> anyhow::Result<Vec<serde_json::Value>> {
    let python = crate::learn_bench::bench_python(&["mujoco", "numpy"])?;
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/mujoco_robots.py");
    let args = [
        "--robots".to_string(),
        robots.join(","),
        "--random-steps".into(),
        RANDOM_STEPS.to_string(),
        "--seeds".into(),
        RANDOM_EPISODES.to_string(),
    ];
    crate::learn_bench::script_json_lines(&python, &script, &args)
}

/// The drives side by side: one row per robot, drive and simulator, then the JSON lines.
fn print_drives(rows: &[serde_json::Value]) {
    println!(
        "\n{:<13} {:<7} {:<10} {:>30} {:>8} {:>6} {:>9}",
        "task", "drive", "simulator", "displacement (m)", "height", "fell", "µs/step"
    );
    let mut sorted: Vec<&serde_json::Value> = rows.iter().collect();
    sorted.sort_by_key(|r| (r["task"].as_str().unwrap_or("").to_string(), r["drive"].as_str().unwrap_or("").to_string()));
    for r in sorted {
        let moved = if r["drive"] == "random" {
            format!(
                "net {:.2} ({:.2}–{:.2})",
                r["net_m_mean"].as_f64().unwrap_or(f64::NAN),
                r["net_m_min"].as_f64().unwrap_or(f64::NAN),
                r["net_m_max"].as_f64().unwrap_or(f64::NAN)
            )
        } else {
            format!("({:.3}, {:.3})", r["dx"].as_f64().unwrap_or(f64::NAN), r["dy"].as_f64().unwrap_or(f64::NAN))
        };
        let height = r["height"].as_f64().map_or("—".to_string(), |h| format!("{h:.3}"));
        println!(
            "{:<13} {:<7} {:<10} {:>30} {:>8} {:>6} {:>9.1}",
            r["task"].as_str().unwrap_or(""),
            r["drive"].as_str().unwrap_or(""),
            r["simulator"].as_str().unwrap_or(""),
            moved,
            height,
            r["fell"].to_string(),
            r["us_per_step"].as_f64().unwrap_or(f64::NAN)
        );
    }
    for r in rows {
        println!("{}", json!({"bench": "sim_drives", "row": r}));
    }
}

/// A Gather robot's µs per env step on one core, fastest of 3: its physics under an
/// open-loop gait (the snake's serpentine, the ant's trot), and the sensing (the 20 bins'
/// readings of 16 objects) on its own.
fn gather_sim<R: praxis_actor::locomotion::Robot>(steps: usize, machine: &serde_json::Value) -> anyhow::Result<()> {
    use praxis_actor::env::Env;
    use praxis_actor::locomotion::gather_env;
    let task = R::TASK;
    let mut env = gather_env::<R>(task, &praxis_proto::config::EnvConfig::default(), 1).context("a Gather task")?;
    let mut obs = vec![0.0; task.info().obs_dim];
    env.reset(&mut obs);
    let mut robot = R::build(env.physics(), &mut praxis_policy::rng::Rng::new(1));
    let (mut physics_us, mut obs_us) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..3 {
        let started = Instant::now();
        for t in 0..steps / 3 {
            robot.step(&R::gait(t as u32))?;
        }
        physics_us = physics_us.min(started.elapsed().as_secs_f64() * 1e6 / (steps / 3) as f64);
        let started = Instant::now();
        for _ in 0..steps / 3 {
            env.write_obs(std::hint::black_box(&mut obs));
        }
        obs_us = obs_us.min(started.elapsed().as_secs_f64() * 1e6 / (steps / 3) as f64);
    }
    for (mode, per_step, obs) in [("physics", physics_us, 0.0), ("physics_obs", physics_us + obs_us, obs_us)] {
        println!("{:<14} {:<14} {:>12.0} {:>11.1} {:>9.2} {:>12.1}", task.name(), mode, 1e6 / per_step, physics_us, obs, 0.0);
        println!(
            "{}",
            json!({"bench": "sim", "task": task.name(), "variant": "source", "mode": mode, "steps_per_s": 1e6 / per_step,
                   "physics_us": physics_us, "obs_us": obs, "inference_us": 0.0, "machine": machine})
        );
    }
    Ok(())
}
