//! `praxis bench learner`: samples/s of each update phase on a synthetic epoch of the
//! real shapes, optionally beside PyTorch running the same updates.

use super::*;

#[derive(Debug, Args)]
pub struct LearnerBenchArgs {
    /// Env steps in the synthetic epoch.
    #[arg(long, default_value_t = 4096)]
    pub steps: usize,
    /// Updates measured (after one warm-up).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    #[arg(long)]
    pub skills: Option<PathBuf>,
    /// Threads of the update (the spec's `learner_threads`) [default: available cores].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also run the same updates in PyTorch (`bench/torch_reference.py`, same shapes,
    /// batch, minibatches, passes and threads) and print the ratio per phase. PyTorch is
    /// installed on first use into a virtual environment (`$PRAXIS_BENCH_VENV`, default
    /// `~/.cache/praxis/bench-venv`), never by the tests.
    #[arg(long)]
    pub against_torch: bool,
}

/// `praxis bench learner`: samples/s of each update phase on a synthetic epoch of the
/// real shapes (slippery_push, DSR), on the CPU device; the flat PPO update as reference.
pub fn learner_bench(args: LearnerBenchArgs) -> anyhow::Result<()> {
    use praxis_learner::rng::Rng;
    let skills = crate::pretrain::skills_for(Task::SlipperyPush, args.skills.as_deref(), MAIN_JOB.algo)?;
    // As the learner process does (and the PyTorch reference, with torch.set_flush_denormal).
    praxis_policy::flush_denormals();
    let threads = args.threads.unwrap_or_else(|| praxis_coordinator::spec::available_cores() as usize).clamp(1, 256);
    let file = praxis_proto::skills::SkillsFile::read(Path::new(&skills)).map_err(anyhow::Error::msg)?;
    let task = Task::SlipperyPush.info();
    // Resolved from a spec, as a run's configuration is.
    let spec = praxis_proto::grpc::RunSpec {
        run_id: "bench-learner".into(),
        task: task.task.to_string(),
        variant: Variant::Downstream.to_string(),
        algo: MAIN_JOB.algo.to_string(),
        actors: 1,
        envs_per_actor: 8,
        epochs: 1,
        steps_per_epoch: args.steps as u64,
        seed: Some(1),
        skills: skills.clone(),
        learner_threads: threads as u32,
        ..Default::default()
    };
    let config =
        praxis_coordinator::spec::resolve(&spec, &std::env::temp_dir().join("praxis-bench-learner")).map_err(|e| anyhow::anyhow!("{e}"))?;
    let device = burn::tensor::Device::flex().autodiff();
    let mut learner = praxis_learner::algo::skill::SkillLearner::new(&config, &device).map_err(anyhow::Error::msg)?;
    let aux = learner.aux();
    let mut rng = Rng::new(7);
    let segments = synthetic_segments(args.steps, file.meta.horizon, task.obs_dim, aux, &mut rng);
    let (groups, _) = praxis_learner::trajectory::group(segments);
    // A-B-A: PyTorch before and after the Praxis phases, so a drift of the machine's speed
    // during the window shows as the spread of the two references, not as a ratio.
    let shapes = TorchShapes { steps: args.steps, obs_dim: task.obs_dim, act_dim: 4, latent_dim: aux.latent, config: &config };
    let torch_before = if args.against_torch { Some(torch_reference(&shapes, threads, args.repeats)?) } else { None };
    let mut phases = skill_phases(&mut learner, &groups, args.repeats, &mut rng);
    let flat_rates = flat_rates(args.steps, args.repeats, threads, &config, &device, &mut rng);
    phases.insert("flat PPO (reference)", flat_rates);
    let machine = crate::machine::machine();
    println!(
        "learner update phases, CPU device (burn flex), {} env steps per epoch, {threads} threads, {} repeats",
        args.steps, args.repeats
    );
    println!("machine: {machine}");
    let torch = match torch_before {
        Some(before) => {
            let after = torch_reference(&shapes, threads, args.repeats)?;
            let both: BTreeMap<String, (f64, f64)> =
                before.iter().filter_map(|(k, a)| after.get(k).map(|b| (k.clone(), (*a, *b)))).collect();
            for (phase, (a, b)) in &both {
                println!("PyTorch {phase}: {a:.0} samples/s before, {b:.0} after the Praxis phases");
            }
            Some(both.into_iter().map(|(k, (a, b))| (k, 0.5 * (a + b))).collect::<BTreeMap<String, f64>>())
        }
        None => None,
    };
    print_phases(&phases, torch.as_ref(), threads, &machine);
    println!("(GPU: burn is built without the cuda/wgpu features; enable one to measure a GPU device)");
    Ok(())
}

/// Synthetic episodes of 100 steps cut into `h`-step segments, with random states,
/// actions and latents and a reward at the end of some: an epoch of the real shapes.
fn synthetic_segments(
    steps_total: usize,
    h: usize,
    obs_dim: usize,
    aux: praxis_proto::frame::Aux,
    rng: &mut praxis_learner::rng::Rng,
) -> Vec<praxis_proto::frame::Segment> {
    let mut segments = Vec::new();
    for (episode, start) in (0..steps_total).step_by(100).enumerate() {
        let length = 100.min(steps_total - start);
        for (index, first) in (0..length).step_by(h).enumerate() {
            let steps = h.min(length - first);
            let last = first + steps == length;
            let mut segment = praxis_proto::frame::Segment {
                policy_version: 1,
                actor_id: 0,
                env_id: 0,
                episode_id: episode as u64,
                segment_index: index as u32,
                flags: if last { praxis_proto::frame::TRUNCATED } else { 0 },
                obs: (0..steps * obs_dim).map(|_| rng.normal() as f32).collect(),
                actions: (0..steps * 4).map(|_| 0.2 * rng.normal() as f32).collect(),
                log_probs: vec![-2.0; steps],
                rewards: (0..steps).map(|_| if rng.uniform() < 0.01 { 1.0 } else { 0.0 }).collect(),
                aux: Vec::new(),
                next_obs: (0..obs_dim).map(|_| rng.normal() as f32).collect(),
            };
            let z: Vec<f32> = (0..aux.latent).map(|_| rng.normal() as f32).collect();
            for _ in 0..steps {
                let a_dec: Vec<f32> = (0..4).map(|_| rng.range(-1.0, 1.0) as f32).collect();
                aux.write(&mut segment.aux, &z, &a_dec, 0.5, -3.0, 0.02);
            }
            segments.push(segment);
        }
    }
    segments
}

/// Samples/s of each phase of the skill update over `repeats` updates (after one warm-up).
fn skill_phases(
    learner: &mut praxis_learner::algo::skill::SkillLearner,
    groups: &[praxis_learner::trajectory::SegmentGroup],
    repeats: usize,
    rng: &mut praxis_learner::rng::Rng,
) -> BTreeMap<&'static str, Vec<f64>> {
    let mut phases: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for repeat in 0..=repeats {
        let update = learner.update_groups(groups, rng);
        if repeat == 0 {
            continue;
        }
        for (phase, time, samples) in [
            ("high-level PPO", "time/high_update_s", "samples/high"),
            ("residual PPO", "time/low_update_s", "samples/low"),
            ("RND", "time/rnd_update_s", "samples/rnd"),
            ("batch building", "time/build_s", "samples/low"),
        ] {
            let (t, n) = (update.scalars[time], update.scalars[samples]);
            phases.entry(phase).or_default().push(n / t);
        }
    }
    phases
}

/// Samples/s of the flat PPO update on `steps` random samples over `repeats` updates
/// (after one warm-up): the reference the skill phases are read against.
fn flat_rates(
    steps: usize,
    repeats: usize,
    threads: usize,
    config: &praxis_proto::config::RunConfig,
    device: &burn::tensor::Device,
    rng: &mut praxis_learner::rng::Rng,
) -> Vec<f64> {
    let task = Task::SlipperyPush.info();
    let mut flat_rates = Vec::new();
    let mut model = praxis_learner::nets::ActorCritic::new(task.obs_dim, 4, 64, device);
    let mut optimizer: burn::optim::ModuleOptimizer = burn::optim::AdamConfig::new().init();
    let batch = praxis_learner::ppo::Batch {
        obs_dim: task.obs_dim,
        act_dim: 4,
        obs: (0..steps * task.obs_dim).map(|_| rng.normal() as f32).collect(),
        actions: (0..steps * 4).map(|_| rng.normal() as f32).collect(),
        log_probs: vec![-4.0; steps],
        advantages: (0..steps).map(|_| rng.normal() as f32).collect(),
        returns: (0..steps).map(|_| rng.normal() as f32).collect(),
        values: vec![0.0; steps],
    };
    for repeat in 0..=repeats {
        let started = Instant::now();
        let options = praxis_learner::ppo::Options::of(&config.ppo, threads);
        let (next, _) = praxis_learner::ppo::update_with(model, &mut optimizer, &batch, &config.ppo, options, rng, device);
        model = next;
        if repeat > 0 {
            flat_rates.push(steps as f64 / started.elapsed().as_secs_f64());
        }
    }
    flat_rates
}

/// The table of phases, with PyTorch's rate and the ratio where one was measured, and a
/// JSON line per phase.
fn print_phases(phases: &BTreeMap<&str, Vec<f64>>, torch: Option<&BTreeMap<String, f64>>, threads: usize, machine: &serde_json::Value) {
    let torch_phase = |phase: &str| match phase {
        "flat PPO (reference)" => Some("flat"),
        "residual PPO" => Some("residual"),
        "RND" => Some("rnd"),
        _ => None,
    };
    println!("{:<24} {:>14}{}", "phase", "samples/s", if torch.is_some() { "    PyTorch samples/s   ratio" } else { "" });
    for (phase, rates) in phases {
        let (mean, spread) = mean_spread(rates);
        let reference = torch.zip(torch_phase(phase)).and_then(|(t, p)| t.get(p).copied());
        match reference {
            Some(reference) => println!("{phase:<24} {mean:>14.0} ± {spread:<6.0} {reference:>14.0}   {:>5.2}x", mean / reference),
            None => println!("{phase:<24} {mean:>14.0} ± {spread:.0}"),
        }
        println!(
            "{}",
            json!({"bench": "learner", "device": "cpu-flex", "phase": phase, "threads": threads, "samples_per_s": mean,
                   "torch_samples_per_s": reference, "ratio_to_torch": reference.map(|r| mean / r), "machine": machine})
        );
    }
}

/// What the PyTorch reference must match of the Praxis phases.
struct TorchShapes<'a> {
    steps: usize,
    obs_dim: usize,
    act_dim: usize,
    latent_dim: usize,
    config: &'a praxis_proto::config::RunConfig,
}

/// A Python with `packages` (each importable by its name): the benchmarks' own virtual
/// environment, made on first use and filled with what a peer comparison asks for
/// (`$PRAXIS_BENCH_VENV`, default `~/.cache/praxis/bench-venv`). Never used by tests.
pub(crate) fn bench_python(packages: &[&str]) -> anyhow::Result<PathBuf> {
    let pairs: Vec<(&str, &str)> = packages.iter().map(|p| (*p, *p)).collect();
    bench_venv_python("", &pairs)
}

/// As [`bench_python`] in the benchmarks' environment named `name` (`<venv>-<name>`; ""
/// for the default), with `packages` as (pip requirement, module it imports).
pub(crate) fn bench_venv_python(name: &str, packages: &[(&str, &str)]) -> anyhow::Result<PathBuf> {
    let base = match std::env::var_os("PRAXIS_BENCH_VENV") {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(std::env::var_os("HOME").context("HOME is not set; set PRAXIS_BENCH_VENV")?).join(".cache/praxis/bench-venv"),
    };
    let venv = if name.is_empty() { base } else { PathBuf::from(format!("{}-{name}", base.display())) };
    let python = venv.join("bin/python");
    let modules: Vec<&str> = packages.iter().map(|p| p.1).collect();
    let requirements: Vec<&str> = packages.iter().map(|p| p.0).collect();
    let import = format!("import {}", modules.join(", "));
    let has_all = |python: &Path| std::process::Command::new(python).args(["-c", &import]).output().is_ok_and(|out| out.status.success());
    if python.exists() && has_all(&python) {
        return Ok(python);
    }
    eprintln!("installing {} into {} (once)", requirements.join(", "), venv.display());
    if !python.exists() {
        let status = std::process::Command::new("python3").arg("-m").arg("venv").arg(&venv).status().context("python3 -m venv")?;
        if !status.success() {
            bail!("python3 -m venv {} failed ({status})", venv.display());
        }
    }
    let status = std::process::Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
        .args(&requirements)
        .status()
        .with_context(|| format!("pip install {}", requirements.join(" ")))?;
    if !status.success() || !has_all(&python) {
        bail!("pip install {} into {} failed ({status})", requirements.join(" "), venv.display());
    }
    Ok(python)
}

/// Runs a benchmark's peer script with `python` and `args`: the JSON object of each line it
/// prints; its failure, with its stderr, is an error.
pub(crate) fn script_json_lines(python: &Path, script: &Path, args: &[String]) -> anyhow::Result<Vec<serde_json::Value>> {
    let out = std::process::Command::new(python).arg(script).args(args).output().with_context(|| script.display().to_string())?;
    if !out.status.success() {
        bail!("{} failed ({}): {}", script.display(), out.status, String::from_utf8_lossy(&out.stderr));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).with_context(|| format!("{} printed {line:?}", script.display())))
        .collect()
}

/// Runs `bench/torch_reference.py` on the shapes of the Praxis phases; samples/s by its
/// phase name (`flat`, `residual`, `rnd`).
fn torch_reference(shapes: &TorchShapes<'_>, threads: usize, repeats: usize) -> anyhow::Result<BTreeMap<String, f64>> {
    let python = bench_python(&["torch", "numpy"])?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/torch_reference.py");
    let (ppo, dsr) = (&shapes.config.ppo, &shapes.config.dsr);
    let args: Vec<String> = [
        ("--steps", shapes.steps.to_string()),
        ("--obs-dim", shapes.obs_dim.to_string()),
        ("--act-dim", shapes.act_dim.to_string()),
        ("--latent-dim", shapes.latent_dim.to_string()),
        ("--hidden", ppo.hidden.to_string()),
        ("--minibatches", ppo.minibatches.to_string()),
        ("--update-epochs", ppo.update_epochs.to_string()),
        ("--clip", ppo.clip.to_string()),
        ("--residual-log-std", dsr.low_init_log_std.to_string()),
        ("--rnd-rounds", dsr.rnd_rounds.to_string()),
        ("--rnd-minibatch", praxis_learner::algo::skill::RND_MINIBATCH.to_string()),
        ("--rnd-hidden", praxis_learner::algo::skill::RND_HIDDEN.to_string()),
        ("--rnd-out", praxis_learner::algo::skill::RND_OUT.to_string()),
        ("--threads", threads.to_string()),
        ("--repeats", repeats.to_string()),
    ]
    .into_iter()
    .flat_map(|(flag, value)| [flag.to_string(), value])
    .collect();
    let mut rates = BTreeMap::new();
    for row in script_json_lines(&python, &script, &args)? {
        if let (Some(phase), Some(rate)) = (row["phase"].as_str(), row["samples_per_s"].as_f64()) {
            rates.insert(phase.to_string(), rate);
        }
    }
    println!("PyTorch {} ({} threads) on the same work: {}", python.display(), threads, script.display());
    Ok(rates)
}
