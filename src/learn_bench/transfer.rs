//! `praxis bench transfer`: arms trained on a source variant, evaluated zero-shot on the
//! downstream one and on the source with its dynamics changed one at a time.

use super::*;

#[derive(Debug, Args)]
pub struct TransferArgs {
    /// Comma-separated tasks with a downstream variant.
    #[arg(long, default_value = "slippery_push,table_cleanup", value_delimiter = ',')]
    pub tasks: Vec<Task>,
    /// Comma-separated arms (see `bench learn --algos`), trained on the source variant.
    #[arg(long, default_value = "ppo,hippo_fixed_p,hippo", value_delimiter = ',')]
    pub algos: Vec<Arm>,
    /// Seeds per arm: `--first-seed` … `--first-seed` + N − 1.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// The first seed (see `bench learn --first-seed`).
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Epochs of training on the source variant.
    #[arg(long, default_value_t = 30)]
    pub epochs: u32,
    #[arg(long, default_value_t = 4096)]
    pub steps_per_epoch: u64,
    /// Evaluation episodes per variant.
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Actor processes per run (default: available cores).
    #[arg(long)]
    pub actors: Option<u32>,
    /// Folder of the runs and the table.
    #[arg(long, default_value = "bench-transfer")]
    pub out: PathBuf,
    /// Override a spec field of every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// The dynamics a transfer table changes, one at a time, from the source variant's: the
/// HiPPO paper's Table 1 form (its mass, friction and gravity) on Praxis's `[env]`.
pub const PERTURBATIONS: &[&str] = &["mass ×2", "table friction ×0.5", "object friction ×0.5", "gripper speed ×0.5", "obs noise 0.01"];

/// The `[env]` of each of [`PERTURBATIONS`] on `task`'s source variant, in order: `base`
/// (the run's own `[env]`) with one field changed from the value the run trained with.
pub fn perturbed(task: Task, base: &praxis_proto::config::EnvConfig) -> anyhow::Result<Vec<praxis_proto::config::EnvConfig>> {
    let Some(p) = praxis_actor::tasks::Params::of_task(task, Variant::Source) else {
        bail!("task {task} is kinematic: no dynamics to perturb");
    };
    let trained = |set: Option<f64>, variant: f32| set.unwrap_or(f64::from(variant));
    Ok(vec![
        praxis_proto::config::EnvConfig { object_density: Some(2.0 * trained(base.object_density, p.object_density)), ..base.clone() },
        praxis_proto::config::EnvConfig { table_friction: Some(0.5 * trained(base.table_friction, p.table_friction)), ..base.clone() },
        praxis_proto::config::EnvConfig { object_friction: Some(0.5 * trained(base.object_friction, p.object_friction)), ..base.clone() },
        praxis_proto::config::EnvConfig { max_speed: Some(0.5 * trained(base.max_speed, p.max_speed)), ..base.clone() },
        praxis_proto::config::EnvConfig { obs_noise: Some(trained(base.obs_noise, p.obs_noise) + 0.01), ..base.clone() },
    ])
}

/// "12.0 %" and its change against `reference` ("12.0 % (−40 %)"; no change when the
/// reference is 0: nothing was learned to transfer).
fn with_change(value: f64, reference: f64) -> String {
    if reference > 0.0 {
        format!("{:.1} % ({:+.0} %)", 100.0 * value, 100.0 * (value - reference) / reference)
    } else {
        format!("{:.1} %", 100.0 * value)
    }
}

/// `praxis bench transfer`: every arm trained on each task's source variant, its final
/// checkpoint evaluated deterministically on the source variant, zero-shot on the
/// downstream one, and on the source with each of its `PERTURBATIONS` — the HiPPO paper's
/// Table 1 on Praxis's tasks. Every setting runs the same episodes (seeds) of each run.
pub fn transfer(args: TransferArgs) -> anyhow::Result<()> {
    if args.tasks.is_empty() || args.algos.is_empty() || args.seeds == 0 || args.episodes == 0 {
        bail!("need at least one task, one arm, one seed and one evaluation episode");
    }
    for task in &args.tasks {
        if !task.variants().contains(&Variant::Downstream) {
            bail!("task {task} has no downstream variant to transfer to");
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let exe = std::env::current_exe()?;
    let runtime = rt();
    let started = Instant::now();
    let mut table = format!(
        "# bench transfer: trained {} epochs × {} env steps on the source variant, evaluated on both ({} episodes each, deterministic), {} seed(s) from {}\n\n\
         success on the training setting, then on each changed one (its change against the training setting's):\n\n\
         | task | arm | source (trained) | downstream | {} |\n|---|---|---|---|{}\n",
        args.epochs,
        args.steps_per_epoch,
        args.episodes,
        args.seeds,
        args.first_seed,
        PERTURBATIONS.join(" | "),
        "---|".repeat(PERTURBATIONS.len())
    );
    for &task in &args.tasks {
        let mut made = BTreeMap::new();
        for arm in &args.algos {
            let base = arm.spec(&args.sets)?;
            let (mut source, mut downstream) = (Vec::new(), Vec::new());
            let mut changed: Vec<Vec<f64>> = vec![Vec::new(); PERTURBATIONS.len()];
            for seed in args.first_seed..args.first_seed.saturating_add(args.seeds) {
                let name = format!("{task}-{}-s{seed}", run_name(&arm.label));
                let run_dir = std::path::absolute(args.out.join(&name))?;
                if run_dir.exists() {
                    std::fs::remove_dir_all(&run_dir)?;
                }
                let skills_file = if arm.needs_skills(&args.sets)? { arm.skills(task, None, &mut made)? } else { String::new() };
                let spec = RunSpec {
                    task: task.to_string(),
                    variant: Variant::Source.to_string(),
                    actors: args.actors.unwrap_or(0),
                    epochs: args.epochs,
                    steps_per_epoch: args.steps_per_epoch,
                    seed,
                    run_dir: name,
                    skills: skills_file,
                    ..base.clone()
                };
                let run_started = Instant::now();
                runtime.block_on(crate::client::run_to_end(exe.clone(), std::path::absolute(&args.out)?, spec))?;
                let config = praxis_proto::config::RunConfig::load(&run_dir).map_err(anyhow::Error::msg)?;
                let eval = |variant| praxis_actor::evaluate::evaluate(&config, None, args.episodes, 1000 + seed, Some(variant));
                let (s, d) = (eval(Variant::Source).map_err(anyhow::Error::msg)?, eval(Variant::Downstream).map_err(anyhow::Error::msg)?);
                let mut perturbed_success = Vec::new();
                for (i, env) in perturbed(task, &config.env)?.into_iter().enumerate() {
                    let config = praxis_proto::config::RunConfig { env, ..config.clone() };
                    let e = praxis_actor::evaluate::evaluate(&config, None, args.episodes, 1000 + seed, Some(Variant::Source))
                        .map_err(anyhow::Error::msg)?;
                    changed[i].push(e.success_rate);
                    perturbed_success.push(e.success_rate);
                }
                eprintln!(
                    "{task} {} seed {seed}: source {:.1}%, downstream {:.1}% ({:.0} s)",
                    arm.label,
                    100.0 * s.success_rate,
                    100.0 * d.success_rate,
                    run_started.elapsed().as_secs_f64()
                );
                println!(
                    "{}",
                    json!({"bench": "transfer", "task": task, "arm": arm.label, "seed": seed, "epochs": args.epochs,
                           "source_success": s.success_rate, "downstream_success": d.success_rate,
                           "source_return": s.mean_return, "downstream_return": d.mean_return,
                           "perturbed_success": PERTURBATIONS.iter().zip(&perturbed_success).map(|(n, v)| (n.to_string(), *v)).collect::<BTreeMap<String, f64>>(),
                           "machine": crate::machine::machine()})
                );
                source.push(s);
                downstream.push(d);
            }
            let mean = |v: &[praxis_actor::evaluate::Evaluation], f: fn(&praxis_actor::evaluate::Evaluation) -> f64| {
                v.iter().map(f).sum::<f64>() / v.len() as f64
            };
            let (ss, ds) = (mean(&source, |e| e.success_rate), mean(&downstream, |e| e.success_rate));
            let cells: Vec<String> = changed.iter().map(|v| with_change(v.iter().sum::<f64>() / v.len() as f64, ss)).collect();
            table.push_str(&format!(
                "| {task} | {} | {:.1} % | {} | {} |\n",
                arm.label,
                100.0 * ss,
                with_change(ds, ss),
                cells.join(" | ")
            ));
        }
    }
    table.push_str(&format!("\nmachine: {}; total wall time {:.0} s\n", crate::machine::machine(), started.elapsed().as_secs_f64()));
    let path = args.out.join("transfer.md");
    std::fs::write(&path, &table)?;
    println!("{table}\ntable: {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each perturbation changes exactly one field of the run's `[env]`, from the value the
    /// run trained with (its own override, else the source variant's).
    #[test]
    fn each_perturbation_changes_one_dynamics_field_from_its_trained_value() {
        let base = praxis_proto::config::EnvConfig { table_friction: Some(0.8), ..Default::default() };
        let changed = perturbed(Task::SlipperyPush, &base).unwrap();
        assert_eq!(changed.len(), PERTURBATIONS.len());
        let p = praxis_actor::tasks::Params::of_task(Task::SlipperyPush, Variant::Source).unwrap();
        assert_eq!(changed[0], praxis_proto::config::EnvConfig { object_density: Some(2.0 * f64::from(p.object_density)), ..base.clone() });
        assert_eq!(changed[1].table_friction, Some(0.4), "half of the run's own 0.8");
        assert_eq!(
            changed[2],
            praxis_proto::config::EnvConfig { object_friction: Some(0.5 * f64::from(p.object_friction)), ..base.clone() }
        );
        assert_eq!(changed[3], praxis_proto::config::EnvConfig { max_speed: Some(0.5 * f64::from(p.max_speed)), ..base.clone() });
        assert_eq!(changed[4], praxis_proto::config::EnvConfig { obs_noise: Some(f64::from(p.obs_noise) + 0.01), ..base.clone() });
        for env in &changed {
            env.check(Task::SlipperyPush).unwrap();
        }
        assert!(perturbed(Task::Reach, &base).is_err());
        assert_eq!(with_change(0.3, 0.6), "30.0 % (-50 %)");
        assert_eq!(with_change(0.3, 0.0), "30.0 %");
    }
}
