//! `praxis bench`: the system benchmarks of BENCHMARKS.md.

use clap::{Args, Subcommand};

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// Segment publish→receive latency and throughput: iceoryx2, in-process channel, tonic loopback.
    Transport,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        BenchWhat::Transport => anyhow::bail!("not yet"),
    }
}
