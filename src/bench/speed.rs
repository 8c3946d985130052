//! `praxis bench speed`: the main job's epoch loop for every algorithm family, run by this
//! build and by a baseline binary in turns within one window; per family the median over
//! the pairs of the ratio of end-to-end training rates, and where each epoch's time goes.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, bail};
use clap::Args;
use praxis_proto::report::EpochReport;
use serde_json::json;

#[derive(Debug, Args)]
pub struct SpeedArgs {
    /// The baseline's `praxis-node` binary, built from an earlier commit (docs/benchmarks.md
    /// has the commands); it runs `praxis train` as this build does.
    #[arg(long)]
    pub baseline: PathBuf,
    /// Alternating pairs per family; single pairs vary by about ±10 %, so at least 5.
    #[arg(long, default_value_t = 5)]
    pub pairs: u32,
    /// Epochs of each run (the first, the warm-up, is left out of every median).
    #[arg(long, default_value_t = 30)]
    pub epochs: u32,
    /// Families to run, by algo (comma-separated) [default: ppo,dsr,reskill,hippo,multires].
    #[arg(long, value_delimiter = ',')]
    pub algos: Vec<praxis_proto::config::Algo>,
    /// Folder of the runs, their logs and `speed.jsonl` (one line per run).
    #[arg(long, default_value = "bench-speed")]
    pub out: PathBuf,
}

/// One algo of each family, on the main job's task and steps per epoch.
const FAMILIES: [&str; 5] = ["ppo", "dsr", "reskill", "hippo", "multires"];

/// The medians of one run's epochs after the first.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunFigures {
    /// End to end (`charts/sps_train`): collection, update, checkpoint and publish.
    pub sps_train: f64,
    pub collect_s: f64,
    pub update_s: f64,
    pub build_s: f64,
    pub checkpoint_s: f64,
    /// The update over the collection.
    pub update_per_collect: f64,
    /// Everything of an epoch that is not collection (update, checkpoint, metrics row,
    /// publish) over the collection: the epoch's wall time from its rate, less collection.
    pub learner_per_collect: f64,
}

/// The median of `values` (NaN for none); the mean of the middle two for an even count.
pub fn median(values: &[f64]) -> f64 {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    if sorted.len() % 2 == 1 { sorted[mid] } else { 0.5 * (sorted[mid - 1] + sorted[mid]) }
}

/// A run's figures from its metrics rows: medians over every epoch but the first (which
/// includes the processes' start). A scalar the rows lack counts as 0 (`time/build_s` of
/// an algo without a separate batch building).
pub fn figures(rows: &[EpochReport]) -> anyhow::Result<RunFigures> {
    let measured: Vec<&EpochReport> = rows.iter().filter(|r| r.epoch > 1).collect();
    if measured.is_empty() {
        bail!("no epoch after the first to measure ({} rows)", rows.len());
    }
    let column = |name: &str| -> Vec<f64> { measured.iter().map(|r| r.scalars.get(name).copied().unwrap_or(0.0)).collect() };
    let (sps, collect, update) = (column("charts/sps_train"), column("time/collect_s"), column("time/update_s"));
    let per_collect = |numerator: &[f64]| -> Vec<f64> { numerator.iter().zip(&collect).map(|(n, c)| n / c.max(1e-9)).collect() };
    let wall: Vec<f64> = measured.iter().zip(&sps).map(|(r, s)| r.env_steps as f64 / s.max(1e-9)).collect();
    let other: Vec<f64> = wall.iter().zip(&collect).map(|(w, c)| (w - c).max(0.0)).collect();
    Ok(RunFigures {
        sps_train: median(&sps),
        collect_s: median(&collect),
        update_s: median(&update),
        build_s: median(&column("time/build_s")),
        checkpoint_s: median(&column("time/prev_checkpoint_s")),
        update_per_collect: median(&per_collect(&update)),
        learner_per_collect: median(&per_collect(&other)),
    })
}

/// Runs `praxis train` of `algo` on the main job's task with `exe` for `epochs` epochs in
/// `dir` (its output in `dir`.log) and returns its metrics rows.
fn train(exe: &Path, algo: &str, epochs: u32, dir: &Path) -> anyhow::Result<Vec<EpochReport>> {
    let _ = std::fs::remove_dir_all(dir);
    let log = dir.with_extension("log");
    let output = std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let run_id = dir.file_name().and_then(|n| n.to_str()).unwrap_or("speed").to_string();
    let task = praxis_proto::registry::MAIN_JOB.task.to_string();
    let status = Command::new(exe)
        .args(["train", "--task", &task, "--algo", algo, "--epochs", &epochs.to_string(), "--seed", "1", "--run-id", &run_id])
        .arg("--run-dir")
        .arg(dir)
        .stdin(Stdio::null())
        .stdout(output.try_clone()?)
        .stderr(output)
        .status()
        .with_context(|| format!("starting {}", exe.display()))?;
    if !status.success() {
        bail!("{} train --algo {algo} failed ({status}); its output is in {}", exe.display(), log.display());
    }
    praxis_proto::metrics::read(&dir.join("metrics.csv")).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))
}

pub fn speed(args: SpeedArgs) -> anyhow::Result<()> {
    if args.pairs == 0 || args.epochs < 2 {
        bail!("--pairs {} --epochs {}: at least one pair of runs of two epochs", args.pairs, args.epochs);
    }
    let this = std::env::current_exe().context("locating this binary")?;
    let baseline = std::path::absolute(&args.baseline)?;
    if !baseline.is_file() {
        bail!("--baseline {}: not a file", baseline.display());
    }
    let algos: Vec<String> = if args.algos.is_empty() {
        FAMILIES.iter().map(|s| s.to_string()).collect()
    } else {
        args.algos.iter().map(|a| a.to_string()).collect()
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let out = std::path::absolute(&args.out)?;
    let mut records = std::fs::File::create(out.join("speed.jsonl"))?;
    let machine = crate::machine::machine();
    println!("bench speed: {} pairs × {} epochs per family, this build against {}", args.pairs, args.epochs, baseline.display());
    println!("machine: {machine}");
    // Skills, clones and demonstrations are made (or found cached) before anything is timed.
    for algo in &algos {
        for (name, exe) in [("baseline", &baseline), ("this", &this)] {
            train(exe, algo, 2, &out.join(format!("warmup-{algo}-{name}")))?;
        }
    }
    let mut results = Vec::new();
    for algo in &algos {
        let mut ratios = Vec::new();
        let mut runs: [Vec<RunFigures>; 2] = [Vec::new(), Vec::new()];
        for pair in 0..args.pairs {
            // Which binary goes first alternates, so a drift of the machine's speed within
            // a pair favours neither.
            let order = if pair % 2 == 0 { [0, 1] } else { [1, 0] };
            let mut figures_of = [None, None];
            for side in order {
                let (name, exe) = if side == 0 { ("baseline", &baseline) } else { ("this", &this) };
                let rows = train(exe, algo, args.epochs, &out.join(format!("{algo}-{name}-{pair}")))?;
                let figures = figures(&rows)?;
                let mut record = serde_json::to_value(figures)?;
                record.as_object_mut().expect("a struct is an object").extend([
                    ("algo".to_string(), json!(algo)),
                    ("binary".to_string(), json!(name)),
                    ("pair".to_string(), json!(pair)),
                    ("epochs".to_string(), json!(args.epochs)),
                    ("machine".to_string(), json!(machine)),
                ]);
                writeln!(records, "{record}")?;
                figures_of[side] = Some(figures);
            }
            let [Some(base), Some(new)] = figures_of else { unreachable!("both sides ran") };
            ratios.push(new.sps_train / base.sps_train);
            println!(
                "  {algo} pair {}: {:.0} → {:.0} env steps/s ({:.3}×)",
                pair + 1,
                base.sps_train,
                new.sps_train,
                ratios[ratios.len() - 1]
            );
            runs[0].push(base);
            runs[1].push(new);
        }
        results.push((algo.clone(), median(&ratios), runs));
    }
    println!();
    println!(
        "| family | baseline sps | this sps | median ratio | update/collect | learner/collect | collect s | update s | build s | checkpoint s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (algo, ratio, [base, new]) in &results {
        let m = |runs: &[RunFigures], f: fn(&RunFigures) -> f64| median(&runs.iter().map(f).collect::<Vec<_>>());
        println!(
            "| {algo} | {:.0} | {:.0} | **{ratio:.3}×** | {:.2} (was {:.2}) | {:.2} (was {:.2}) | {:.3} | {:.3} | {:.3} | {:.3} |",
            m(base, |r| r.sps_train),
            m(new, |r| r.sps_train),
            m(new, |r| r.update_per_collect),
            m(base, |r| r.update_per_collect),
            m(new, |r| r.learner_per_collect),
            m(base, |r| r.learner_per_collect),
            m(new, |r| r.collect_s),
            m(new, |r| r.update_s),
            m(new, |r| r.build_s),
            m(new, |r| r.checkpoint_s),
        );
    }
    println!("records: {}", out.join("speed.jsonl").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(epoch: u32, sps: f64, collect: f64, update: f64) -> EpochReport {
        let scalars = [("charts/sps_train", sps), ("time/collect_s", collect), ("time/update_s", update), ("time/prev_checkpoint_s", 0.01)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        EpochReport { epoch, env_steps: 4096, scalars, ..Default::default() }
    }

    #[test]
    fn the_median_of_an_odd_and_an_even_count_and_of_none() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn a_runs_figures_leave_out_the_first_epoch_and_split_the_epoch_into_collection_and_the_rest() {
        // Epoch 1 is far off (the start); 4096 steps at 8192/s is 0.5 s of which 0.2 s collects.
        let rows = vec![row(1, 100.0, 9.0, 9.0), row(2, 8192.0, 0.2, 0.25), row(3, 8192.0, 0.2, 0.25), row(4, 8192.0, 0.2, 0.25)];
        let f = figures(&rows).unwrap();
        assert_eq!(f.sps_train, 8192.0);
        assert_eq!(f.collect_s, 0.2);
        assert!((f.update_per_collect - 1.25).abs() < 1e-12, "{f:?}");
        assert!((f.learner_per_collect - 1.5).abs() < 1e-12, "{f:?}");
        assert_eq!(f.build_s, 0.0, "a scalar the rows lack counts as 0");
        assert!(figures(&rows[..1]).is_err(), "one epoch leaves nothing to measure");
    }
}
