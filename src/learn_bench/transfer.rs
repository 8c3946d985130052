//! `praxis bench transfer`: arms trained on a source variant, evaluated zero-shot on the
//! downstream one and on the source with its dynamics changed one at a time.

use super::*;

#[derive(Debug, Args)]
pub struct TransferArgs {
    /// Comma-separated tasks (a task without a downstream variant, reach, is evaluated on
    /// its changed dynamics only).
    #[arg(long, default_value = "reach,slippery_push,table_cleanup", value_delimiter = ',')]
    pub tasks: Vec<Task>,
    /// Comma-separated arms (see `bench learn --algos`), trained on the source variant: by
    /// default flat PPO, HiPPO from scratch with random and fixed periods, each with its
    /// information bottleneck (the default) and without it, and HiPPO adapting the
    /// extracted skills with both periods (on tasks with demonstrations; the adapted
    /// decoder reads the whole state, so without the bottleneck).
    #[arg(long, default_value = TRANSFER_ARMS, value_delimiter = ',')]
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
    /// Episodes of the dataset the skills of the arms that adapt them are made from (see
    /// `bench learn --demos`; the committed transfer records used 600).
    #[arg(long, default_value_t = crate::demos::EPISODES)]
    pub demos: u64,
    /// Folder of the runs and the table.
    #[arg(long, default_value = "bench-transfer")]
    pub out: PathBuf,
    /// Override a spec field of every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Train nothing: evaluate the completed runs `praxis bench learn` left in DIR
    /// (`<task>-<arm>-s<seed>`, each with its `bench.json`), as trained there; `--epochs`,
    /// `--steps-per-epoch`, `--actors` and `--set` then do not apply (and are refused).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["epochs", "steps_per_epoch", "actors", "sets"])]
    pub from_runs: Option<PathBuf>,
}

/// `bench transfer`'s default arms.
pub const TRANSFER_ARMS: &str =
    "ppo,hippo,hippo_fixed_p,hippo+hippo.bottleneck=false,hippo_fixed_p+hippo.bottleneck=false,hippo_adapt,hippo_adapt_fixed_p";

/// The dynamics a transfer table changes, one at a time, from the source variant's: the
/// HiPPO paper's Table 1 form on Praxis's `[env]`. The manipulation tasks' first five;
/// Gather's the paper's own four changes of the robot, as the paper's launch script makes
/// them (rllab-finetuning's `sandbox/finetuning/runs/pg_test.py`, `--param_name`): the first
/// half of the MuJoCo model's bodies, degrees of freedom or geoms, world first, times 1.5
/// (the ant's inertia 1.3); [`gather_table1`] maps them. The observation noise applies to both.
pub const PERTURBATIONS: &[&str] = &[
    "mass ×2",
    "table friction ×0.5",
    "object friction ×0.5",
    "gripper speed ×0.5",
    "obs noise 0.01",
    "robot mass ×1.5",
    "joint damping ×1.5",
    "robot inertia ×1.5 (ant ×1.3)",
    "friction ×1.5",
];

/// The value a run trained with: its own `[env]` setting, else the variant's.
fn trained(set: Option<f64>, variant: f32) -> f64 {
    set.unwrap_or(f64::from(variant))
}

/// Table 1's changes on a Gather robot with the `[env]` it trained with, as `pg_test.py`
/// makes them; `None` for a change a run's own `[env]` already sets the field of (its
/// mass, inertia or damping, fixed or ranged), which a first-half change would undo. Its multipliers scale the first half of each MuJoCo array, the world body
/// and the root's unactuated dofs included:
///
/// - mass and inertia: bodies 0–2 of 6 for the snake (the world, the head and the second
///   link: `scaled_bodies` 2), 0–6 of 14 for the ant (the world, the torso, the front left
///   leg's three bodies and the front right leg's first two: `scaled_bodies` 6); the
///   snake's inertia ×1.5, the ant's ×1.3;
/// - damping: dofs 0–3 of 7 for the snake (its root's three, undamped, and the first
///   hinge), 0–6 of 14 for the ant (the free joint's six, undamped, and the first hip):
///   `damped_joints` 1, at 1.5 × the joint's own damping (the snake's 0 stays 0);
/// - friction: geoms 4–6 of the snake's 10 (it touches nothing, so nothing changes) and
///   0–8 of the ant's 18, the floor among them; MuJoCo takes the larger of two geoms'
///   frictions, so every contact of the ant's is 1.5 × as rough: `floor_friction` ×1.5.
fn gather_table1(task: Task, base: &praxis_proto::config::EnvConfig) -> [Option<praxis_proto::config::EnvConfig>; 4] {
    use praxis_actor::locomotion::{Robot, ant::Ant, snake::Snake};
    use praxis_proto::config::EnvConfig;
    let snake = task == Task::SnakeGather;
    let (bodies, inertia, damping) = if snake { (2, 1.5, Snake::JOINT_DAMPING) } else { (6, 1.3, Ant::JOINT_DAMPING) };
    // A change of the first bodies (or joints) alone would also take the rest back to the
    // variant's values where the run set its own: no such change is made for that run.
    let r = &base.randomize;
    let own_bodies = base.scaled_bodies.is_some() || base.mass_scale.is_some() || base.inertia_scale.is_some();
    let own_bodies = own_bodies || r.mass_scale.is_some() || r.inertia_scale.is_some();
    let own_joints = base.damped_joints.is_some() || base.joint_damping.is_some() || r.joint_damping.is_some();
    let scaled = |env: EnvConfig| (!own_bodies).then_some(EnvConfig { scaled_bodies: Some(bodies), ..env });
    [
        scaled(EnvConfig { mass_scale: Some(1.5), ..base.clone() }),
        (!own_joints).then(|| EnvConfig { joint_damping: Some(1.5 * f64::from(damping)), damped_joints: Some(1), ..base.clone() }),
        scaled(EnvConfig { inertia_scale: Some(inertia), ..base.clone() }),
        (!snake).then(|| EnvConfig { floor_friction: Some(1.5 * trained(base.floor_friction, Ant::FRICTION)), ..base.clone() }),
    ]
}

/// The `[env]` of each of [`PERTURBATIONS`] on `task`'s source variant, in order: `base`
/// (the run's own `[env]`) with one field changed from the value the run trained with;
/// `None` where the task has no such constant (reach, kinematic, has neither mass nor
/// friction; Gather has no gripper, the snake no contacts, the manipulation tasks no robot
/// joints).
pub fn perturbed(task: Task, base: &praxis_proto::config::EnvConfig) -> Vec<Option<praxis_proto::config::EnvConfig>> {
    use praxis_proto::config::EnvConfig;
    if task.info().reward == praxis_proto::registry::Reward::Gather {
        let mut changed = vec![None, None, None, None];
        changed.push(Some(EnvConfig { obs_noise: Some(trained(base.obs_noise, 0.0) + 0.01), ..base.clone() }));
        changed.extend(gather_table1(task, base));
        return changed;
    }
    let source = praxis_actor::tasks::Params::of_task(task, Variant::Source);
    let (max_speed, obs_noise) = source.as_ref().map_or((praxis_actor::reach::MAX_SPEED, 0.0), |p| (p.max_speed, p.obs_noise));
    let mut changed: Vec<Option<EnvConfig>> = match source {
        Some(p) => vec![
            Some(EnvConfig { object_density: Some(2.0 * trained(base.object_density, p.object_density)), ..base.clone() }),
            Some(EnvConfig { table_friction: Some(0.5 * trained(base.table_friction, p.table_friction)), ..base.clone() }),
            Some(EnvConfig { object_friction: Some(0.5 * trained(base.object_friction, p.object_friction)), ..base.clone() }),
        ],
        None => vec![None; 3],
    };
    changed.push(Some(EnvConfig { max_speed: Some(0.5 * trained(base.max_speed, max_speed)), ..base.clone() }));
    changed.push(Some(EnvConfig { obs_noise: Some(trained(base.obs_noise, obs_noise) + 0.01), ..base.clone() }));
    changed.extend([None, None, None, None]);
    changed
}

/// "12.0 %" (a success rate; a return "4.38") and its change against `reference`
/// ("12.0 % (−40 %)"; no change when the reference is not positive: nothing was learned
/// to transfer).
fn with_change(value: f64, reference: f64, axis: Axis) -> String {
    let shown = figure_text(axis, value) + axis.unit();
    if reference > 0.0 { format!("{shown} ({:+.0} %)", 100.0 * (value - reference) / reference) } else { shown }
}

/// Trains `arm` on `task`'s source variant at `seed` into `--out`/`name`; its configuration.
fn train_source(
    args: &TransferArgs,
    arm: &Arm,
    task: Task,
    seed: u64,
    name: &str,
    made: &mut BTreeMap<(Vec<usize>, u32), String>,
    runtime: &tokio::runtime::Runtime,
) -> anyhow::Result<praxis_proto::config::RunConfig> {
    let run_dir = std::path::absolute(args.out.join(name))?;
    if run_dir.exists() {
        std::fs::remove_dir_all(&run_dir)?;
    }
    let skills_file = if arm.needs_skills(&args.sets)? { arm.skills(task, None, args.demos, made)? } else { String::new() };
    let spec = RunSpec {
        task: task.to_string(),
        variant: Variant::Source.to_string(),
        actors: args.actors.unwrap_or(0),
        epochs: args.epochs,
        steps_per_epoch: args.steps_per_epoch,
        seed: Some(seed),
        run_dir: name.to_string(),
        skills: skills_file,
        ..arm.spec(&args.sets)?
    };
    runtime.block_on(crate::client::run_to_end(std::env::current_exe()?, std::path::absolute(&args.out)?, spec))?;
    praxis_proto::config::RunConfig::load(&run_dir).map_err(anyhow::Error::msg)
}

/// The configuration of a completed run of `praxis bench learn` in `run_dir` (`None`: no
/// run completed there, no bench.json); a bench.json that is not a completion record, or
/// a config.toml that does not load, is an error naming it.
pub(super) fn recorded_run(run_dir: &Path) -> anyhow::Result<Option<praxis_proto::config::RunConfig>> {
    let path = run_dir.join("bench.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("--from-runs: {}", path.display())),
    };
    serde_json::from_str::<Completed>(&text).with_context(|| format!("--from-runs: {}: not a completion record", path.display()))?;
    praxis_proto::config::RunConfig::load(run_dir).map(Some).map_err(|e| anyhow::anyhow!("--from-runs: {}: {e}", run_dir.display()))
}

/// `praxis bench transfer`: every arm trained on each task's source variant, its final
/// checkpoint evaluated deterministically on the source variant, zero-shot on the
/// downstream one (where the task has one), and on the source with each of its
/// `PERTURBATIONS` — the HiPPO paper's Table 1 on Praxis's tasks. Every setting runs the
/// same episodes (seeds) of each run. Writes `transfer.md` (the table, then every seed's
/// values) and `transfer.jsonl` (one record per run) into `--out`.
pub fn transfer(args: TransferArgs) -> anyhow::Result<()> {
    if args.tasks.is_empty() || args.algos.is_empty() || args.seeds == 0 || args.episodes == 0 {
        bail!("need at least one task, one arm, one seed and one evaluation episode");
    }
    if args.episodes > MAX_EVAL_EPISODES {
        bail!("--episodes {}: at most {MAX_EVAL_EPISODES}", args.episodes);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let runtime = rt();
    let started = Instant::now();
    let columns: Vec<&str> = ["downstream"].into_iter().chain(PERTURBATIONS.iter().copied()).collect();
    let mut trained = std::collections::BTreeSet::new();
    let mut body = String::new();
    let mut per_seed = format!("\n## Per seed\n\nsource (trained), {}:\n\n", columns.join(", "));
    let mut records = String::new();
    let mut skipped = Vec::new();
    for &task in &args.tasks {
        let axis = Axis::of(task);
        let percent = |v: Option<f64>| v.map_or_else(|| "—".to_string(), |v| with_change(v, 0.0, axis));
        let mut made = BTreeMap::new();
        for arm in &args.algos {
            if arm.needs_skills(&args.sets)? && task.info().dataset.is_none() {
                skipped.push(format!("{} on {task} (no demonstrations to extract skills from)", arm.label));
                continue;
            }
            // Per seed: the source's success, then each column's (`None`: no such setting).
            let mut rows: Vec<(f64, Vec<Option<f64>>)> = Vec::new();
            for seed in args.first_seed..args.first_seed.saturating_add(args.seeds) {
                let name = format!("{task}-{}-s{seed}", run_name(&arm.label));
                let run_started = Instant::now();
                let config = match &args.from_runs {
                    Some(dir) => match recorded_run(&dir.join(&name))? {
                        Some(config) => config,
                        None => {
                            skipped.push(format!("{} seed {seed} on {task} (no completed run {name} in {})", arm.label, dir.display()));
                            continue;
                        }
                    },
                    None => train_source(&args, arm, task, seed, &name, &mut made, &runtime)?,
                };
                trained.insert(format!("{} epochs × {} env steps", config.epochs, config.steps_per_epoch));
                let success = |config: &praxis_proto::config::RunConfig, variant| {
                    praxis_actor::evaluate::evaluate(config, None, args.episodes, eval_seed(config)?, Some(variant))
                        .map(|e| if axis == Axis::Return { e.mean_return } else { e.success_rate })
                        .map_err(anyhow::Error::msg)
                };
                let source = success(&config, Variant::Source)?;
                let mut changed =
                    vec![if task.variants().contains(&Variant::Downstream) { Some(success(&config, Variant::Downstream)?) } else { None }];
                for env in perturbed(task, &config.env) {
                    changed.push(match env {
                        Some(env) => Some(success(&praxis_proto::config::RunConfig { env, ..config.clone() }, Variant::Source)?),
                        None => None,
                    });
                }
                eprintln!(
                    "{task} {} seed {seed}: source {} ({:.0} s)",
                    arm.label,
                    percent(Some(source)),
                    run_started.elapsed().as_secs_f64()
                );
                let record = json!({"bench": "transfer", "task": task, "arm": arm.label, "seed": seed, "run": name,
                       "epochs": config.epochs, "steps_per_epoch": config.steps_per_epoch, "episodes": args.episodes, "source_success": source,
                       "changed_success": columns.iter().zip(&changed).map(|(n, v)| (n.to_string(), *v)).collect::<BTreeMap<String, Option<f64>>>(),
                       "machine": crate::machine::machine(), "commit": commit(&args.out)});
                println!("{record}");
                records.push_str(&format!("{record}\n"));
                let cells: Vec<String> = changed.iter().map(|v| percent(*v)).collect();
                per_seed.push_str(&format!("- {task} {} seed {seed}: {}, {}\n", arm.label, percent(Some(source)), cells.join(", ")));
                rows.push((source, changed));
            }
            if rows.is_empty() {
                continue;
            }
            let n = rows.len() as f64;
            let source = rows.iter().map(|(s, _)| s).sum::<f64>() / n;
            let cells: Vec<String> = (0..columns.len())
                .map(|i| {
                    let values: Option<Vec<f64>> = rows.iter().map(|(_, c)| c[i]).collect();
                    values.map_or_else(|| "—".to_string(), |v| with_change(v.iter().sum::<f64>() / n, source, axis))
                })
                .collect();
            body.push_str(&format!("| {task} | {} | {} | {} |\n", arm.label, percent(Some(source)), cells.join(" | ")));
        }
    }
    let from = args.from_runs.as_ref().map_or_else(String::new, |dir| format!(" (the runs of {})", dir.display()));
    let mut table = format!(
        "# bench transfer: trained {}{from} on the source variant, {} evaluation episodes per setting (deterministic), seeds {}–{}\n\n\
         Success (a task without success: mean return) on the training setting, then on each changed one (its change against \
         the training setting's; — where the task has no such setting):\n\n| task | arm | source (trained) | {} |\n|---|---|---|{}\n{body}",
        trained.into_iter().collect::<Vec<_>>().join(" / "),
        args.episodes,
        args.first_seed,
        args.first_seed.saturating_add(args.seeds - 1),
        columns.join(" | "),
        "---|".repeat(columns.len())
    );
    if !skipped.is_empty() {
        table.push_str(&format!("\nnot run: {}\n", skipped.join("; ")));
    }
    table.push_str(&per_seed);
    table.push_str(&format!(
        "\nmachine: {}; commit {}; total wall time {:.0} s\n",
        crate::machine::machine(),
        commit(&args.out).unwrap_or_else(|| "unknown".into()),
        started.elapsed().as_secs_f64()
    ));
    let path = args.out.join("transfer.md");
    std::fs::write(&path, &table)?;
    std::fs::write(args.out.join("transfer.jsonl"), &records)?;
    println!("{table}\ntable: {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--from-runs` evaluates only what `bench learn` completed: a missing run is none, a
    /// bad record an error naming it.
    #[test]
    fn a_missing_run_is_none_and_a_bad_record_is_refused_by_path() {
        let dir = std::env::temp_dir().join(format!("praxis-from-runs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(recorded_run(&dir).unwrap().is_none(), "no bench.json: no completed run");
        std::fs::write(dir.join("bench.json"), "{}").unwrap();
        let err = format!("{:#}", recorded_run(&dir).unwrap_err());
        assert!(err.contains("not a completion record"), "{err}");
        let spec = RunSpec { task: "reach".into(), algo: "ppo".into(), epochs: 1, ..Default::default() };
        std::fs::write(dir.join("bench.json"), serde_json::to_string(&Completed::of(&spec, 1.0, &dir).unwrap()).unwrap()).unwrap();
        let err = recorded_run(&dir).unwrap_err().to_string();
        assert!(err.contains("--from-runs") && err.contains(&dir.display().to_string()), "a completed run without its config: {err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Each perturbation changes exactly one field of the run's `[env]`, from the value the
    /// run trained with (its own override, else the source variant's).
    #[test]
    fn each_perturbation_changes_one_dynamics_field_from_its_trained_value() {
        let base = praxis_proto::config::EnvConfig { table_friction: Some(0.8), ..Default::default() };
        let all = perturbed(Task::SlipperyPush, &base);
        assert_eq!(all.len(), PERTURBATIONS.len());
        assert!(all[5..].iter().all(Option::is_none), "no robot joints to change: {all:?}");
        let changed: Vec<_> = all.into_iter().take(5).map(Option::unwrap).collect();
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
        // reach, kinematic, has neither mass nor friction; its speed and noise change.
        let reach = perturbed(Task::Reach, &praxis_proto::config::EnvConfig::default());
        assert!(reach[..3].iter().all(Option::is_none), "{reach:?}");
        assert_eq!(reach[3].as_ref().unwrap().max_speed, Some(0.625), "{reach:?}");
        assert_eq!(reach[4].as_ref().unwrap().obs_noise, Some(0.01), "{reach:?}");
        for env in reach.iter().flatten() {
            env.check(Task::Reach).unwrap();
        }
        assert!(praxis_proto::config::EnvConfig { table_friction: Some(0.5), ..Default::default() }.check(Task::Reach).is_err());
        assert!(reach[5..].iter().all(Option::is_none), "{reach:?}");
        // Gather: the robot's mass, damping and inertia, and the noise; no gripper, no friction.
        let base = praxis_proto::config::EnvConfig { activity_range: Some(8.0), ..Default::default() };
        let gather = perturbed(Task::SnakeGather, &base);
        assert!(gather[..4].iter().all(Option::is_none) && gather[8].is_none(), "{gather:?}");
        let gather: Vec<_> = gather[4..8].iter().map(|e| e.clone().unwrap()).collect();
        assert_eq!(gather[0], praxis_proto::config::EnvConfig { obs_noise: Some(0.01), ..base.clone() });
        assert_eq!(gather[1], praxis_proto::config::EnvConfig { mass_scale: Some(1.5), scaled_bodies: Some(2), ..base.clone() });
        assert_eq!(
            gather[2],
            praxis_proto::config::EnvConfig { joint_damping: Some(0.0), damped_joints: Some(1), ..base.clone() },
            "the snake's 0, scaled"
        );
        assert_eq!(gather[3], praxis_proto::config::EnvConfig { inertia_scale: Some(1.5), scaled_bodies: Some(2), ..base.clone() });
        for env in &gather {
            env.check(Task::SnakeGather).unwrap();
        }
        // A run that set its own mass scale gets no first-half mass or inertia change.
        let own = perturbed(Task::SnakeGather, &praxis_proto::config::EnvConfig { mass_scale: Some(2.0), ..Default::default() });
        assert!(own[5].is_none() && own[7].is_none() && own[6].is_some(), "{own:?}");
        // The ant: six of its 13 bodies, its first hip's damping from its own 1, inertia
        // ×1.3, and the floor's friction.
        let ant = perturbed(Task::AntGather, &praxis_proto::config::EnvConfig::default());
        let ant_env = |i: usize| ant[i].clone().unwrap();
        assert_eq!((ant_env(5).mass_scale, ant_env(5).scaled_bodies), (Some(1.5), Some(6)));
        assert_eq!((ant_env(6).joint_damping, ant_env(6).damped_joints), (Some(1.5), Some(1)));
        assert_eq!((ant_env(7).inertia_scale, ant_env(7).scaled_bodies), (Some(1.3), Some(6)));
        assert_eq!(ant_env(8).floor_friction, Some(1.5));
        for env in ant.iter().flatten() {
            env.check(Task::AntGather).unwrap();
        }
        assert_eq!(with_change(0.3, 0.6, Axis::SuccessRate), "30.0 % (-50 %)");
        assert_eq!(with_change(0.3, 0.0, Axis::SuccessRate), "30.0 %");
        assert_eq!(with_change(4.09, 5.11, Axis::Return), "4.09 (-20 %)");
    }
}
