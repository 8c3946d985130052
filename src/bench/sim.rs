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

pub(super) fn sim(task: Option<praxis_proto::config::Task>, variant: praxis_proto::config::Variant, steps: usize) -> anyhow::Result<()> {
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
    use praxis_actor::locomotion::{ant, snake};
    for task in gathers {
        if task == SnakeGather {
            gather_sim::<snake::Snake>(steps, &machine, |t| snake::serpentine(t).to_vec())?;
        } else {
            gather_sim::<ant::Ant>(steps, &machine, |t| ant::trot(t).to_vec())?;
        }
    }
    Ok(())
}

/// A Gather robot's µs per env step on one core, fastest of 3: its physics under an
/// open-loop `gait` (the snake's serpentine, the ant's trot), and the sensing (the 20 bins'
/// readings of 16 objects) on its own.
fn gather_sim<R: praxis_actor::locomotion::Robot>(
    steps: usize,
    machine: &serde_json::Value,
    gait: fn(u32) -> Vec<f32>,
) -> anyhow::Result<()> {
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
            robot.step(&gait(t as u32))?;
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
