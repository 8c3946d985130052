//! `praxis bench with-without`: the DSR paper's Fig. 8. Each completed run's final
//! checkpoint of a residual refinement (dsr, reskill, multires_dsr) plays the same episodes
//! twice, deterministically, those of bench learn's final evaluation: with its skills as
//! refined ("With") and with the skills as extracted, a = a_dec, under the same trained
//! high-level policy ("Without"). The difference is what the refinement adds to the
//! skills' optimality; it is reported per seed.

use super::*;

#[derive(Debug, Args)]
pub struct WithWithoutArgs {
    /// The folder `praxis bench learn` ran in, with its runs' checkpoints
    /// (`<task>-<arm>-s<seed>`, each completed: its `bench.json`).
    #[arg(long, value_name = "DIR")]
    pub from_runs: PathBuf,
    /// Comma-separated tasks.
    #[arg(long, default_value = "slippery_push,table_cleanup,pyramid_stack,complex_hook", value_delimiter = ',')]
    pub tasks: Vec<Task>,
    /// Comma-separated arms, as `bench learn --algos` named them: residual refinements.
    #[arg(long, default_value = "dsr", value_delimiter = ',')]
    pub algos: Vec<Arm>,
    #[arg(long, default_value_t = 4)]
    pub seeds: u64,
    #[arg(long, default_value_t = 201)]
    pub first_seed: u64,
    /// Evaluation episodes per run and setting (the same episodes for both).
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Folder of the table (`with_without.md`) and records (`with_without.jsonl`).
    #[arg(long, default_value = "bench-with-without")]
    pub out: PathBuf,
}

/// The most evaluation episodes per run and setting.
pub const MAX_EPISODES: u32 = 100_000;

/// One run's two evaluations.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WithWithout {
    pub task: String,
    pub arm: String,
    pub seed: u64,
    pub epoch: u32,
    pub episodes: u32,
    /// Success rate (a task without success: mean return) with the refinement and without.
    pub with: f64,
    pub without: f64,
}

/// The table of `records`: per task and arm, With and Without (mean over seeds), their
/// difference and every seed's.
/// The records of a `with_without.jsonl` (none when the file is absent): [`claims::read_jsonl`].
pub fn read_records(path: &Path) -> anyhow::Result<Vec<WithWithout>> {
    claims::read_jsonl(path)
}

pub fn table_text(records: &[WithWithout], episodes: u32) -> String {
    let mut text = format!(
        "# bench with-without: the same high-level policy with refined skills (With) and with the skills as extracted (Without)\n\n\
         Each run's final checkpoint, deterministic, on the same {episodes} episodes per setting; success (a task without success: \
         mean return), mean over seeds, With − Without per seed:\n\n| task | arm | With | Without | With − Without | per seed |\n|---|---|---|---|---|---|\n"
    );
    let mut groups: BTreeMap<(&str, &str), Vec<&WithWithout>> = BTreeMap::new();
    for r in records {
        groups.entry((r.task.as_str(), r.arm.as_str())).or_default().push(r);
    }
    for ((task, arm), runs) in groups {
        let axis = task.parse::<Task>().map_or(Axis::SuccessRate, Axis::of);
        let n = runs.len() as f64;
        let (with, without) = (runs.iter().map(|r| r.with).sum::<f64>() / n, runs.iter().map(|r| r.without).sum::<f64>() / n);
        let figure = |v: f64| figure_text(axis, v) + axis.unit();
        let per_seed: Vec<String> = runs.iter().map(|r| format!("s{} {}", r.seed, signed(axis, r.with - r.without))).collect();
        text.push_str(&format!(
            "| {task} | {arm} | {} | {} | {} | {} |\n",
            figure(with),
            figure(without),
            signed(axis, with - without),
            per_seed.join(", ")
        ));
    }
    text
}

/// A difference as the tables print a figure, with its sign (of success rates, in points).
fn signed(axis: Axis, value: f64) -> String {
    let text = figure_text(axis, value.abs()) + if axis == Axis::SuccessRate { " pt" } else { "" };
    if value < 0.0 { format!("−{text}") } else { format!("+{text}") }
}

pub fn with_without(args: WithWithoutArgs) -> anyhow::Result<()> {
    if args.tasks.is_empty() || args.algos.is_empty() || args.seeds == 0 || args.episodes == 0 || args.episodes > MAX_EPISODES {
        bail!("need at least one task, arm and seed, and 1 … {MAX_EPISODES} episodes (--episodes {})", args.episodes);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let (mut records, mut not_run) = (Vec::new(), Vec::new());
    for &task in &args.tasks {
        let axis = Axis::of(task);
        for arm in &args.algos {
            for seed in args.first_seed..args.first_seed.saturating_add(args.seeds) {
                let name = format!("{task}-{}-s{seed}", run_name(&arm.label));
                let Some(config) = transfer::recorded_run(&args.from_runs.join(&name))? else {
                    not_run.push(format!("{} seed {seed} on {task} (no completed run {name})", arm.label));
                    continue;
                };
                // The same episodes for both, and bench learn's final evaluation's.
                let eval_seed = eval_seed(&config)?;
                let play = |refined: bool| {
                    let playback = praxis_actor::evaluate::Playback { video: None, refined };
                    praxis_actor::evaluate::evaluate_as(&config, None, args.episodes, eval_seed, None, playback)
                        .map_err(|e| anyhow::anyhow!("{name}: {e}"))
                };
                let (with, without) = (play(true)?, play(false)?);
                let value = |e: &praxis_proto::report::Evaluation| axis.pick(e.success_rate, e.mean_return);
                let record = WithWithout {
                    task: task.to_string(),
                    arm: arm.label.clone(),
                    seed,
                    epoch: with.epoch,
                    episodes: args.episodes,
                    with: value(&with),
                    without: value(&without),
                };
                eprintln!("{name}: with {:.3}, without {:.3}", record.with, record.without);
                records.push(record);
            }
        }
    }
    if records.is_empty() {
        bail!("no completed run to evaluate in {}: {}", args.from_runs.display(), not_run.join("; "));
    }
    let lines: String = records.iter().map(|r| serde_json::to_string(r).map(|l| l + "\n")).collect::<Result<_, _>>()?;
    std::fs::write(args.out.join("with_without.jsonl"), lines)?;
    let mut table = table_text(&records, args.episodes);
    if !not_run.is_empty() {
        table.push_str(&format!("\nnot run: {}\n", not_run.join("; ")));
    }
    table.push_str(&format!("\nmachine: {}\n", crate::machine::machine()));
    let path = args.out.join("with_without.md");
    std::fs::write(&path, &table)?;
    println!("{table}\ntable: {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_averages_seeds_and_signs_each_difference() {
        let record = |seed, with, without| WithWithout {
            task: "table_cleanup".into(),
            arm: "dsr".into(),
            seed,
            epoch: 500,
            episodes: 100,
            with,
            without,
        };
        let table = table_text(&[record(201, 0.9, 0.5), record(202, 0.4, 0.6)], 100);
        let row = table.lines().find(|l| l.starts_with("| table_cleanup")).expect("a row");
        assert_eq!(row, "| table_cleanup | dsr | 65.0 % | 55.0 % | +10.0 pt | s201 +40.0 pt, s202 −20.0 pt |", "{table}");
    }
}
