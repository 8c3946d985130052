//! `praxis bench table`: a benchmark folder's tables, plots and summary from its run
//! records alone.

use super::*;

#[derive(Debug, Args)]
pub struct TableArgs {
    /// A `praxis bench learn --out` folder: the run records in it (`<task>-<arm>-s<seed>/`
    /// with bench.json, config.toml and metrics.csv) are read; nothing is run.
    pub folder: PathBuf,
    /// Where to write the tables, plots and summary (default: the folder itself).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One run record of a benchmark folder.
pub(super) struct Record {
    pub(super) task: Task,
    pub(super) label: String,
    pub(super) config: praxis_proto::config::RunConfig,
    pub(super) epochs: Vec<EpochMetrics>,
    pub(super) wall_s: f64,
    pub(super) recorded: Recorded,
}

/// Reads the record in `run_dir`, if it is a completed benchmark run: bench.json, its
/// config.toml and a metrics.csv with every epoch. The arm's label is the folder's name
/// between `<task>-` and `-s<seed>`.
pub(super) fn read_record(run_dir: &Path) -> anyhow::Result<Option<Record>> {
    let Ok(text) = std::fs::read_to_string(run_dir.join("bench.json")) else { return Ok(None) };
    let completed: Completed = serde_json::from_str(&text).with_context(|| format!("{}/bench.json", run_dir.display()))?;
    let config = praxis_proto::config::RunConfig::load(run_dir).map_err(|e| anyhow::anyhow!("{}: {e}", run_dir.display()))?;
    let name = run_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let label = name
        .strip_prefix(&format!("{}-", config.task))
        .and_then(|rest| rest.strip_suffix(&format!("-s{}", config.seed)))
        .ok_or_else(|| anyhow::anyhow!("{}: not named <task>-<arm>-s<seed> after its config.toml", run_dir.display()))?
        .to_string();
    let rows = praxis_proto::metrics::read(&run_dir.join("metrics.csv")).map_err(|e| anyhow::anyhow!("{}: {e}", run_dir.display()))?;
    let epochs: Vec<EpochMetrics> = rows.into_iter().map(praxis_coordinator::supervisor::epoch_metrics).collect();
    if epochs.len() != completed.epochs as usize || !epochs.iter().zip(1..).all(|(e, n)| e.epoch == n) {
        bail!("{}: metrics.csv holds {} epochs, bench.json says {}", run_dir.display(), epochs.len(), completed.epochs);
    }
    Ok(Some(Record { task: config.task, label, config, epochs, wall_s: completed.wall_s, recorded: recorded(run_dir) }))
}

/// Every run record of the benchmark folder `folder` ([`read_record`] of each sub-folder),
/// in the order of the folders' names.
pub(super) fn read_records(folder: &Path) -> anyhow::Result<Vec<Record>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(folder)
        .with_context(|| format!("reading {}", folder.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let mut records = Vec::new();
    for dir in &dirs {
        records.extend(read_record(dir)?);
    }
    Ok(records)
}

/// `praxis bench table`: the tables, plots and summary of a benchmark folder, recomputed
/// from its run records alone (no skills, no runs), as `bench learn` writes them.
pub fn table(args: TableArgs) -> anyhow::Result<()> {
    let mut records = read_records(&args.folder)?;
    let Some(first) = records.first() else { bail!("{} holds no run records (<task>-<arm>-s<seed>/bench.json)", args.folder.display()) };
    // Budgets in simulator steps: an arm with action repeat counts decisions.
    let steps = |c: &praxis_proto::config::RunConfig| c.steps_per_epoch * u64::from(c.env.repeat());
    let (variant, epochs, steps_per_epoch) = (first.config.variant, first.config.epochs, steps(&first.config));
    if let Some(other) =
        records.iter().find(|r| (r.config.variant, r.config.epochs, steps(&r.config)) != (variant, epochs, steps_per_epoch))
    {
        bail!(
            "{}: runs of another variant or budget ({} × {} steps of {}) than {} ({} × {} of {})",
            args.folder.display(),
            other.config.epochs,
            steps(&other.config),
            other.config.variant,
            first.label,
            epochs,
            steps_per_epoch,
            variant
        );
    }
    // Arms in the order of Algo::ALL, then by label; seeds in order.
    records.sort_by_key(|r| (r.task as usize, Algo::ALL.iter().position(|a| *a == r.config.algo), r.label.clone(), r.config.seed));
    let mut tasks: Vec<Task> = records.iter().map(|r| r.task).collect();
    tasks.dedup();
    let mut algos: Vec<Arm> = Vec::new();
    let mut outcome = Outcome::new(epochs, Instant::now(), &args.folder);
    let mut seeds = 0;
    let first_seed = records.iter().map(|r| r.config.seed).min().unwrap_or(1);
    for record in records {
        if !algos.iter().any(|a| a.label == record.label) {
            algos.push(Arm {
                label: record.label.clone(),
                algo: record.config.algo,
                sets: Vec::new(),
                horizons: None,
                skill_dagger_rounds: 0,
                file: None,
            });
        }
        let repeat = u64::from(record.config.env.repeat());
        outcome.add(record.task, &record.label, in_simulator_steps(record.epochs, repeat), record.wall_s, record.recorded);
        seeds = seeds.max(outcome.runs[&(record.task, record.label)].len() as u64);
    }
    let out = args.out.unwrap_or_else(|| args.folder.clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let learn_args = LearnArgs {
        task: Vec::new(),
        variant,
        algos: Vec::new(),
        seeds,
        first_seed,
        budget: u64::from(epochs) * steps_per_epoch,
        fresh: false,
        steps_per_epoch,
        actors: None,
        skills: None,
        demos: crate::demos::EPISODES,
        out,
        sets: Vec::new(),
        eval_episodes: 0,
    };
    let count = outcome.runs.values().map(Vec::len).sum::<usize>();
    write_summary(&learn_args, &tasks, &algos, &outcome, &format!("{count} run records of {}", args.folder.display()))
}

/// The heading above [`grid`]'s table in a summary file.
pub const GRID_HEADING: &str = "final success by arm and task (the README's summary):";

/// The summary's grid: a row per arm, a column per task, each cell the final success
/// (mean ± half-range over seeds; — where the arm has no runs on the task). README.md
/// shows the reporting folder's grid as it is.
pub(super) fn grid(tasks: &[Task], algos: &[Arm], outcome: &Outcome) -> String {
    let names: Vec<String> = tasks.iter().map(ToString::to_string).collect();
    let mut grid = format!("\n{GRID_HEADING}\n\n| algo | {} |\n|---|{}\n", names.join(" | "), "---|".repeat(tasks.len()));
    for arm in algos {
        let cells: Vec<String> = tasks
            .iter()
            .map(|&task| match outcome.runs.get(&(task, arm.label.clone())) {
                Some(runs) => {
                    let axis = crate::plot::Axis::of(task);
                    let (mean, spread) = mean_spread(&finals(runs, axis));
                    let unit = if axis == crate::plot::Axis::SuccessRate { " %" } else { " (return)" };
                    format!("{} ± {}{unit}", figure_text(axis, mean), figure_text(axis, spread))
                }
                None => "—".to_string(),
            })
            .collect();
        grid.push_str(&format!("| {} | {} |\n", arm.label, cells.join(" | ")));
    }
    grid
}

/// The lines of the table that follows the line `heading` in `text` (empty if none does):
/// [`grid`]'s in a summary file under [`GRID_HEADING`] (the README test's reader).
#[cfg(test)]
pub fn table_after<'a>(text: &'a str, heading: &str) -> Vec<&'a str> {
    text.lines().skip_while(|l| *l != heading).skip(1).skip_while(|l| l.is_empty()).take_while(|l| l.starts_with('|')).collect()
}

/// An arm's final evaluations: mean ± half-range over the seeds evaluated, then each
/// seed's ("—" for a run without one).
fn eval_cell(axis: Axis, evals: &[Option<FinalEval>]) -> String {
    let values: Vec<Option<f64>> = evals.iter().map(|e| e.as_ref().map(|e| axis.pick(e.success_rate, e.mean_return))).collect();
    let known: Vec<f64> = values.iter().flatten().copied().collect();
    let cells: Vec<String> = values.iter().map(|v| v.map_or_else(|| "—".into(), |v| figure_text(axis, v))).collect();
    if known.is_empty() {
        return cells.join(" / ");
    }
    let (mean, spread) = mean_spread(&known);
    format!("{} ± {}: {}", figure_text(axis, mean), figure_text(axis, spread), cells.join(" / "))
}

/// The multi-resolution arms' table of which resolution their decisions choose (and its
/// plot); empty for a task without them.
fn choice_report(
    args: &LearnArgs,
    task: Task,
    algos: &[Arm],
    results: &BTreeMap<(Task, String), Vec<Vec<EpochMetrics>>>,
) -> anyhow::Result<String> {
    // The multi-resolution arms: which resolution their decisions choose, epoch by epoch
    // (the multi-resolution paper's Fig. 7), as the mean over seeds.
    let mut choices = Vec::new();
    let mut choice_rows = String::new();
    for arm in algos {
        let runs = &results[&(task, arm.label.clone())];
        let length = runs.iter().map(Vec::len).min().unwrap_or(0);
        let Some(first) = runs.first().and_then(|r| r.first()) else { continue };
        let mut horizons: Vec<u32> =
            first.scalars.keys().filter_map(|k| k.strip_prefix("choice/frac_h").and_then(|h| h.parse().ok())).collect();
        horizons.sort_unstable();
        for h in &horizons {
            let key = format!("choice/frac_h{h}");
            let at = |i: usize| runs.iter().map(|r| r[i].scalars.get(&key).copied().unwrap_or(0.0)).sum::<f64>() / runs.len() as f64;
            let points: Vec<(f64, f64)> = (0..length).map(|i| (runs[0][i].total_env_steps as f64, at(i))).collect();
            if length > 0 {
                choice_rows.push_str(&format!("| {} | H = {h} | {:.1} | {:.1} |\n", arm.label, 100.0 * at(0), 100.0 * at(length - 1)));
            }
            choices.push(Series { label: format!("{} h{h}", arm.label), points, band: Vec::new() });
        }
    }
    if choice_rows.is_empty() {
        return Ok(String::new());
    }
    let text = format!(
        "\nchoice of resolution (share of decisions, mean over seeds):\n\n| algo | resolution | first epoch | last epoch |\n|---|---|---|---|\n{choice_rows}"
    );
    let plot = args.out.join(format!("{task}-{}-choice.svg", args.variant));
    write_learning_curves(&plot, &format!("{task} {}: choice of resolution", args.variant), &choices)?;
    println!("choice plot: {}", plot.display());
    Ok(text)
}

/// A task's table and plot (and the choice-of-resolution plot of multi-resolution arms) in
/// `--out`; returns the task's rows of the summary table.
pub(super) fn task_report(args: &LearnArgs, task: Task, algos: &[Arm], outcome: &Outcome) -> anyhow::Result<String> {
    let Outcome { runs: results, walls, machines, commits, provenance, evals, epochs, started, .. } = outcome;
    let machine = joined(machines, Some(task), "; ");
    let (epochs, started) = (*epochs, *started);
    let axis = Axis::of(task);
    let (name, unit) = (if axis == Axis::SuccessRate { "success rate" } else { "mean return" }, axis.unit());
    // The table: success at equal env steps (quarters of the budget), smoothed over 3 epochs.
    let checkpoints: Vec<usize> = [0.25, 0.5, 0.75, 1.0].iter().map(|f| ((epochs as f64 * f).ceil() as usize).max(1) - 1).collect();
    let mut table = format!(
        "# bench learn: {} ({}), {}, {} env steps per run\n\n{name} (mean ± half-range over seeds, mean of 3 epochs) at env steps:\n\n| algo |",
        task,
        args.variant,
        args.seeds_text(),
        args.budget
    );
    for &c in &checkpoints {
        table.push_str(&format!(" {} |", (c as u64 + 1) * args.steps_per_epoch));
    }
    // Runs evaluated at the end get a column of it; a folder without any has none.
    let arm_evals = |arm: &Arm| evals.get(&(task, arm.label.clone())).map_or(&[][..], Vec::as_slice);
    let eval_episodes: BTreeSet<u32> = algos.iter().flat_map(|a| arm_evals(a).iter().flatten().map(|e| e.episodes)).collect();
    let eval_column = if eval_episodes.is_empty() {
        String::new()
    } else {
        let n: Vec<String> = eval_episodes.iter().map(u32::to_string).collect();
        format!(" final by evaluation ({} episodes), per seed |", n.join(" / "))
    };
    table.push_str(&format!(" final, per seed |{eval_column} steps to 50 % | wall s/run | learned from |\n|---|"));
    table.push_str(&"---|".repeat(checkpoints.len() + 4 + usize::from(!eval_episodes.is_empty())));
    table.push('\n');
    let mut series = Vec::new();
    let mut summary = String::new();
    for arm in algos {
        let algo = &arm.label;
        let key = (task, algo.clone());
        let runs = &results[&key];
        table.push_str(&format!("| {algo} |"));
        for &c in &checkpoints {
            let values: Vec<f64> = runs.iter().filter(|r| r.len() > c).map(|r| smoothed(r, c, 3, axis)).collect();
            let (mean, spread) = mean_spread(&values);
            table.push_str(&format!(" {} ± {} |", figure_text(axis, mean), figure_text(axis, spread)));
            println!(
                "{}",
                json!({"bench": "learn", "task": task, "variant": args.variant, "algo": algo, "env_steps": (c as u64 + 1) * args.steps_per_epoch,
                       "success_mean": mean, "success_spread": spread, "seeds": values.len(), "machine": machine})
            );
        }
        let finals = finals(runs, axis);
        let per_seed: Vec<String> = finals.iter().map(|&f| figure_text(axis, f)).collect();
        table.push_str(&format!(" {} |", per_seed.join(" / ")));
        if !eval_episodes.is_empty() {
            table.push_str(&format!(" {} |", eval_cell(axis, arm_evals(arm))));
        }
        let to_half: Vec<Option<u64>> = runs.iter().map(|r| steps_to_half(r, axis)).collect();
        let shown: Vec<String> = to_half.iter().map(|s| s.map_or("—".into(), |s| s.to_string())).collect();
        table.push_str(&format!(" {} |", shown.join(" / ")));
        let learned_from = provenance.get(&key).map(|p| p.iter().cloned().collect::<Vec<_>>().join("; ")).unwrap_or_default();
        table.push_str(&format!(" {:.0} | {learned_from} |\n", mean_spread(&walls[&key]).0));
        let (mean, spread) = mean_spread(&finals);
        let reached: Vec<f64> = to_half.iter().flatten().map(|&s| s as f64).collect();
        let half = if reached.is_empty() {
            format!("— (0 of {})", runs.len())
        } else {
            format!("{:.0} ({} of {})", reached.iter().sum::<f64>() / reached.len() as f64, reached.len(), runs.len())
        };
        summary.push_str(&format!("| {task} | {algo} | {} ± {}{unit} | {half} |\n", figure_text(axis, mean), figure_text(axis, spread)));
        let length = runs.iter().map(Vec::len).min().unwrap_or(0);
        let points: Vec<(f64, f64)> = (0..length)
            .map(|i| (runs[0][i].total_env_steps as f64, runs.iter().map(|r| axis.of_epoch(&r[i])).sum::<f64>() / runs.len() as f64))
            .collect();
        // The band is over seeds of the 3-epoch means, the tables' own figure per seed.
        let band = (0..length)
            .map(|i| {
                let values: Vec<f64> = runs.iter().map(|r| smoothed(r, i, 3, axis)).collect();
                let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
                (runs[0][i].total_env_steps as f64, lo, hi)
            })
            .collect();
        series.push(Series { label: algo.to_string(), points, band });
    }
    table.push_str(&choice_report(args, task, algos, results)?);
    let runs_wall: f64 = algos.iter().flat_map(|arm| &walls[&(task, arm.label.clone())]).sum();
    table.push_str(&format!(
        "\nmachine: {}; commit: {}; wall time of the runs {runs_wall:.0} s, of this invocation {:.0} s\n",
        machine,
        joined(commits, Some(task), ", "),
        started.elapsed().as_secs_f64()
    ));
    let plot = args.out.join(format!("{task}-{}.svg", args.variant));
    write_curves(&plot, &format!("{task} {}", args.variant), &series, axis)?;
    let table_path = args.out.join(format!("{task}-{}.md", args.variant));
    std::fs::write(&table_path, &table)?;
    println!("{table}\ntable: {}\nplot: {}", table_path.display(), plot.display());
    Ok(summary)
}
