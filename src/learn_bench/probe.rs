//! `praxis probe-rnd` (DSR appendix D.4): a short probing run, then suggested (k, c) of
//! the RND weight from the histogram of its prediction errors.

use super::*;

#[derive(Debug, Args)]
pub struct ProbeArgs {
    #[arg(long, default_value = "slippery_push")]
    pub task: Task,
    #[arg(long, default_value = "downstream")]
    pub variant: Variant,
    /// Epochs of the probing run.
    #[arg(long, default_value_t = 10)]
    pub epochs: u32,
    #[arg(long, default_value_t = 4096)]
    pub steps_per_epoch: u64,
    #[arg(long)]
    pub skills: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value = "runs")]
    pub runs_root: PathBuf,
}

/// `praxis probe-rnd`: a short DSR run; the RND errors of its epochs; suggested (k, c).
pub fn probe_rnd(args: ProbeArgs) -> anyhow::Result<()> {
    let skills = crate::pretrain::skills_for(args.task, args.skills.as_deref(), MAIN_JOB.algo)?;
    let spec = RunSpec {
        task: args.task.to_string(),
        variant: args.variant.to_string(),
        algo: MAIN_JOB.algo.to_string(),
        epochs: args.epochs,
        steps_per_epoch: args.steps_per_epoch,
        seed: Some(args.seed),
        skills,
        dsr: Some(DsrOverrides::default()),
        ..Default::default()
    };
    let exe = std::env::current_exe()?;
    let epochs = rt().block_on(crate::client::run_to_end(exe, args.runs_root.clone(), spec))?;
    let get = |e: &EpochMetrics, key: &str| e.scalars.get(key).copied().unwrap_or(f64::NAN);
    println!("epoch  rnd error p10       p50       p90     mean α   success");
    for e in &epochs {
        println!(
            "{:>5}  {:>13.5} {:>9.5} {:>9.5}  {:>8.3}  {:>7.1}%",
            e.epoch,
            get(e, "rnd/error_p10"),
            get(e, "rnd/error_p50"),
            get(e, "rnd/error_p90"),
            get(e, "alpha/mean"),
            100.0 * e.success_rate
        );
    }
    if epochs.len() < 3 {
        bail!("the probing run needs at least 3 epochs (--epochs)");
    }
    let (second, last) = (&epochs[1], &epochs[epochs.len() - 1]);
    // DSR D.4 reads the error histogram over training: errors of pairs refined often
    // concentrate low late in training, pairs seen once hover above. Epoch 1 is the
    // untrained predictor (every error is at its arbitrary initial scale), so "seen once"
    // is epoch 2's median and "refined" the last epoch's median. S(e) rises from 5 % to
    // 95 % of α_max between them: c at the midpoint, k = −2 ln 19 / (novel − refined).
    let novel = get(second, "rnd/error_p50");
    let refined = get(last, "rnd/error_p50");
    if !(novel.is_finite() && refined.is_finite()) || novel <= refined {
        bail!("the errors did not separate (seen once {novel:.5}, refined {refined:.5}); probe longer (--epochs)");
    }
    let c = (novel + refined) / 2.0;
    let k = -2.0 * 19f64.ln() / (novel - refined);
    println!("\nseen once (epoch 2 median) {novel:.5}, refined (epoch {} median) {refined:.5}", last.epoch);
    println!("suggested: rnd_k = {k:.1}, rnd_c = {c:.5}   (--set dsr.rnd_k={k:.1} --set dsr.rnd_c={c:.5})");
    println!("{}", json!({"probe": "rnd", "task": args.task, "novel": novel, "refined": refined, "rnd_k": k, "rnd_c": c}));
    Ok(())
}
