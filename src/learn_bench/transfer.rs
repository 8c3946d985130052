//! `praxis bench transfer`: arms trained on a source variant, evaluated zero-shot on the
//! downstream one.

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

/// `praxis bench transfer`: every arm trained on each task's source variant, its final
/// checkpoint evaluated deterministically on the source and (zero-shot) on the downstream
/// variant — the HiPPO paper's Table 1 on Praxis's tasks.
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
         | task | arm | source success | downstream success | change | source return | downstream return |\n|---|---|---|---|---|---|---|\n",
        args.epochs, args.steps_per_epoch, args.episodes, args.seeds, args.first_seed
    );
    for &task in &args.tasks {
        let mut made = BTreeMap::new();
        for arm in &args.algos {
            let base = arm.spec(&args.sets)?;
            let (mut source, mut downstream) = (Vec::new(), Vec::new());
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
                           "source_return": s.mean_return, "downstream_return": d.mean_return, "machine": crate::machine::machine()})
                );
                source.push(s);
                downstream.push(d);
            }
            let mean = |v: &[praxis_actor::evaluate::Evaluation], f: fn(&praxis_actor::evaluate::Evaluation) -> f64| {
                v.iter().map(f).sum::<f64>() / v.len() as f64
            };
            let (ss, ds) = (mean(&source, |e| e.success_rate), mean(&downstream, |e| e.success_rate));
            let change = if ss > 0.0 { format!("{:+.0} %", 100.0 * (ds - ss) / ss) } else { "—".into() };
            table.push_str(&format!(
                "| {task} | {} | {:.1} % | {:.1} % | {change} | {:.3} | {:.3} |\n",
                arm.label,
                100.0 * ss,
                100.0 * ds,
                mean(&source, |e| e.mean_return),
                mean(&downstream, |e| e.mean_return)
            ));
        }
    }
    table.push_str(&format!("\nmachine: {}; total wall time {:.0} s\n", crate::machine::machine(), started.elapsed().as_secs_f64()));
    let path = args.out.join("transfer.md");
    std::fs::write(&path, &table)?;
    println!("{table}\ntable: {}", path.display());
    Ok(())
}
