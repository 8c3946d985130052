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
struct Record {
    task: Task,
    label: String,
    config: praxis_proto::config::RunConfig,
    epochs: Vec<EpochMetrics>,
    wall_s: f64,
    recorded: Recorded,
}

/// Reads the record in `run_dir`, if it is a completed benchmark run: bench.json, its
/// config.toml and a metrics.csv with every epoch. The arm's label is the folder's name
/// between `<task>-` and `-s<seed>`.
fn read_record(run_dir: &Path) -> anyhow::Result<Option<Record>> {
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

/// `praxis bench table`: the tables, plots and summary of a benchmark folder, recomputed
/// from its run records alone (no skills, no runs), as `bench learn` writes them.
pub fn table(args: TableArgs) -> anyhow::Result<()> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.folder)
        .with_context(|| format!("reading {}", args.folder.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let mut records = Vec::new();
    for dir in &dirs {
        records.extend(read_record(dir)?);
    }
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
    let mut outcome = Outcome::new(epochs, Instant::now());
    let mut seeds = 0;
    let first_seed = records.iter().map(|r| r.config.seed).min().unwrap_or(1);
    for record in records {
        if !algos.iter().any(|a| a.label == record.label) {
            algos.push(Arm { label: record.label.clone(), algo: record.config.algo, sets: Vec::new(), horizons: None, file: None });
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
        out,
        sets: Vec::new(),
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
