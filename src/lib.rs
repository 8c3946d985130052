//! The `praxis` command line: train, serve, inspect and stop runs, benchmark the system.
//! The hidden `learner` and `actor` subcommands are what the coordinator launches.
//!
//! The modules read as a tree, each using only those below it:
//!
//! - commands: [`bench`](mod@bench) (`praxis bench …`) → [`learn_bench`] (`bench learn`, `bench
//!   learner`, `probe-rnd`, `plot`) → [`client`] (`train`, `serve`, the control
//!   commands, and the in-process coordinator the others start) → [`pretrain`] →
//!   [`demos`]; [`render`] on its own;
//! - shared helpers: [`spec_file`] (run specs in TOML), [`plot`] (learning curves),
//!   [`machine`] (what a figure was measured on).

// The flags' doc comments are clap's help text, whose <PLACEHOLDERS> read as HTML to rustdoc.
#![allow(rustdoc::invalid_html_tags)]

pub mod bench;
pub mod chaos;
pub mod client;
pub mod demos;
pub mod host;
pub mod learn_bench;
pub mod machine;
pub mod plot;
pub mod pretrain;
pub mod render;
pub mod spec_file;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// The learner's TensorBoard images: the actor crate's drawing of a checkpoint's episode.
fn render_checkpoint(
    config: &praxis_proto::config::RunConfig,
    checkpoint: &std::path::Path,
    seed: u64,
    frames: usize,
) -> Result<(Vec<u8>, usize, usize), String> {
    let image = praxis_actor::evaluate::checkpoint_strip(config, checkpoint, seed, frames)?;
    Ok((image.to_png(), image.width, image.height))
}

/// Default address of `praxis serve` and of the client commands.
pub const DEFAULT_SERVER: &str = "127.0.0.1:50051";

#[derive(Debug, Parser)]
#[command(name = "praxis", version, about = "Train hierarchical skill-based robot policies on an actor-learner runtime")]
pub struct Cli {
    /// Log format on stderr (the level comes from RUST_LOG).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a policy: starts an in-process coordinator unless --server is given.
    Train(TrainArgs),
    /// Continue a failed or stopped run from its latest checkpoint.
    Resume(ResumeArgs),
    /// Serve the coordinator's gRPC API.
    Serve(ServeArgs),
    /// An actor host on another machine: joins a coordinator, runs actors for its runs,
    /// relays their segments and the weights over gRPC.
    Host(host::HostArgs),
    /// List the actor hosts of a coordinator (connected first).
    Hosts {
        /// The coordinator's address.
        #[arg(long, default_value = DEFAULT_SERVER)]
        server: String,
    },
    /// Show one run, or list every run.
    Status(RunRef),
    /// Follow a run's epochs live.
    Watch(RunRef),
    /// Stop a run and clean up its processes and shared memory.
    Stop(RunRef),
    /// Record scripted demonstrations into a cached safetensors dataset.
    Demos(demos::DemosArgs),
    /// Extract skills (VAE + prior) and BC policies from demonstrations, cached by content.
    Pretrain(pretrain::PretrainArgs),
    /// DSR appendix D.4: a short probing run, then suggested (k, c) of the RND weight from
    /// the histogram of prediction errors.
    ProbeRnd(learn_bench::ProbeArgs),
    /// Draw the learning curves of one or several runs into a PNG.
    Plot(PlotArgs),
    /// N deterministic episodes of a run's latest (or a given) checkpoint: success rate
    /// and return, as a table line and one JSON line.
    Evaluate(EvaluateArgs),
    /// Draw an episode (top and side views) into a PNG strip.
    Render(render::RenderArgs),
    /// The tasks, their variants and every `[env]` parameter with its value per variant.
    Tasks,
    /// This machine's numeric identity: what decides the bits of a fixed-seed run (the
    /// key of the golden fixtures, `tests/fixtures/golden/<identity>/`).
    Machine,
    /// Measure the system (docs/benchmarks.md).
    Bench(bench::BenchArgs),
    /// One worker of `praxis demos` (launched by it).
    #[command(hide = true)]
    DemosWorker(demos::WorkerArgs),
    /// The learner process of a run (launched by the coordinator).
    #[command(hide = true)]
    Learner {
        #[arg(long)]
        run_dir: PathBuf,
        /// Continue from the run directory's latest checkpoint.
        #[arg(long)]
        resume: bool,
    },
    /// An actor process of a run (launched by the coordinator).
    #[command(hide = true)]
    Actor {
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long)]
        actor_id: u32,
        /// Restarts so far (set by the coordinator when it restarts a dead actor).
        #[arg(long, default_value_t = 0)]
        incarnation: u32,
        /// Continue from the actor state in the checkpoint a resumed learner starts from.
        #[arg(long)]
        resume: bool,
    },
}

/// The actor count: a number or `auto` (one per available core).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActorCount {
    Auto,
    Count(u32),
}

impl std::str::FromStr for ActorCount {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            n => match n.parse::<u32>() {
                Ok(0) | Err(_) => Err(format!("--actors {n:?}: expected a positive number or \"auto\"")),
                Ok(n) => Ok(Self::Count(n)),
            },
        }
    }
}

/// Flags of `praxis train`; every one left out comes from `--config`, then `--set`, then
/// the built-in defaults.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// A run spec in TOML (see `praxis_proto`'s `RunConfig` for the fields).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one field of the spec: `--set ppo.clip=0.1` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Task the actors simulate: reach, slippery_push, table_cleanup, pyramid_stack,
    /// complex_hook [default: slippery_push].
    #[arg(long)]
    pub task: Option<praxis_proto::config::Task>,
    /// Task variant: source or downstream [default: downstream for skill-based algos, else source].
    #[arg(long)]
    pub variant: Option<praxis_proto::config::Variant>,
    /// Learning algorithm: dsr, no_refinement, direct_refinement, reskill, spirl, ppo,
    /// ppo_bc, hippo [default: dsr for tasks with demonstrations, ppo for reach].
    #[arg(long)]
    pub algo: Option<praxis_proto::config::Algo>,
    /// Skills file of `praxis pretrain` [default: made (or reused) from the task's dataset].
    #[arg(long)]
    pub skills: Option<PathBuf>,
    /// Actor processes: a number, or "auto" for one per available core [default: auto].
    #[arg(long)]
    pub actors: Option<ActorCount>,
    /// Environments each actor steps in lockstep [default: 8].
    #[arg(long)]
    pub envs_per_actor: Option<u32>,
    /// Epochs to train [default: 20; 500 for the main job, with no task and no algo].
    #[arg(long)]
    pub epochs: Option<u32>,
    /// Environment steps per epoch, over all actors [default: 4096].
    #[arg(long)]
    pub steps_per_epoch: Option<u64>,
    /// Environment steps per rollout segment [default: 16; the skill horizon H for skill-based algos; hippo's longest period for hippo].
    #[arg(long)]
    pub segment_steps: Option<u32>,
    /// Seed of every random stream of the run [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Threads of the learner's update: a number, or "auto" for one per available core
    /// [default: auto].
    #[arg(long)]
    pub learner_threads: Option<ActorCount>,
    /// The newest checkpoints the run keeps (older `epoch-*` folders are deleted)
    /// [default: 5].
    #[arg(long)]
    pub keep_checkpoints: Option<u32>,
    /// The run's folder [default: runs/<run-id>/].
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// The run's id [default: <task>-<date>-<time>-<random>].
    #[arg(long)]
    pub run_id: Option<String>,
    /// A running `praxis serve` to start the run on, instead of an in-process coordinator.
    #[arg(long)]
    pub server: Option<String>,
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to bind; a non-loopback address needs a bearer token.
    #[arg(long, default_value = DEFAULT_SERVER)]
    pub bind: SocketAddr,
    /// File holding the bearer token every RPC must carry (`authorization: Bearer <token>`);
    /// default: the `PRAXIS_TOKEN` variable. Clients send `PRAXIS_TOKEN`.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Refuse to start without a token, also on loopback (where no token is the default,
    /// for one user's own machine).
    #[arg(long)]
    pub require_token: bool,
    /// File of host credentials, one `NAME TOKEN` a line (`#` starts a comment): a host
    /// sending TOKEN may only join runs (praxis.v1.Hosts), and only as host NAME; NAME `*`
    /// is a fleet credential, any name. A host's slot in a run takes back only the
    /// credential it joined with. Needs an admin token.
    #[arg(long, value_name = "FILE")]
    pub host_credentials: Option<PathBuf>,
    /// The server's TLS certificate chain (PEM); with --tls-key, every connection is TLS.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The private key of --tls-cert (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// A CA (PEM) whose certificate every client must present (mutual TLS).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_client_ca: Option<PathBuf>,
    /// Folder of runs that do not name a run_dir.
    #[arg(long, default_value = "runs")]
    pub runs_root: PathBuf,
    /// Folder every skills file a run names must lie in (a path relative to it, or an
    /// absolute one inside it): where `praxis pretrain` caches them by default.
    #[arg(long, default_value = crate::client::CACHE_DIR)]
    pub skills_root: PathBuf,
    /// Runs running or starting at once; past it StartRun and ResumeRun are refused
    /// (RESOURCE_EXHAUSTED).
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_runs)]
    pub max_runs: usize,
    /// Open WatchRun streams per run.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_watchers_per_run)]
    pub max_watchers_per_run: usize,
    /// MiB the run store must have free for a run to start or resume.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().min_free_bytes >> 20)]
    pub min_free_mb: u64,
    /// The largest request the control service decodes, in KiB.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_message_bytes >> 10)]
    pub max_message_kb: usize,
    /// MiB the runs root may hold for a run to start or resume there; 0 = no cap.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_store_bytes >> 20)]
    pub max_store_mb: u64,
    /// Evaluate calls running at once; past it Evaluate is refused (RESOURCE_EXHAUSTED).
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_evaluations)]
    pub max_evaluations: usize,
    /// Named snapshots (Checkpoint calls) one run may hold; past it Checkpoint is refused.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_snapshots_per_run)]
    pub max_snapshots_per_run: usize,
    /// Finished runs kept in memory and listed by ListRuns; older ones are still found in
    /// their folders by GetRun and ResumeRun.
    #[arg(long, default_value_t = praxis_coordinator::Limits::default().max_finished_runs)]
    pub max_finished_runs: usize,
}

#[derive(Debug, Args)]
pub struct ResumeArgs {
    /// The run's folder.
    pub run_dir: PathBuf,
    /// Actor processes of the resumed run [default: as before].
    #[arg(long)]
    pub actors: Option<u32>,
    /// A running `praxis serve` to resume the run on, instead of an in-process coordinator.
    #[arg(long)]
    pub server: Option<String>,
}

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The run's folder.
    pub run_dir: PathBuf,
    /// A checkpoint folder of the run [default: checkpoints/latest].
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    #[arg(long, default_value_t = 20)]
    pub episodes: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The task variant to evaluate on [default: the run's]; another one is zero-shot
    /// transfer (a policy trained on `source` evaluated on `downstream`).
    #[arg(long)]
    pub variant: Option<praxis_proto::config::Variant>,
    /// Write every episode as an animated GIF (`episode-NNN.gif`, one frame per step) here.
    #[arg(long, value_name = "DIR")]
    pub video: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run directories (each with a metrics.csv).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// The image to write: SVG when it ends in `.svg`, PNG otherwise.
    #[arg(long, default_value = "learning_curves.png")]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct RunRef {
    /// The run (for `status`: omit to list every run).
    pub run_id: Option<String>,
    /// The coordinator's address.
    #[arg(long, default_value = DEFAULT_SERVER)]
    pub server: String,
}

fn init_tracing(format: LogFormat, default_level: &str) {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_ansi(ansi).with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("the tokio runtime should start")
}

fn evaluate(args: EvaluateArgs) -> anyhow::Result<()> {
    if args.episodes == 0 || args.episodes > 100_000 {
        anyhow::bail!("--episodes {}: must be in 1..=100000", args.episodes);
    }
    let config = praxis_proto::config::RunConfig::load(&args.run_dir).map_err(anyhow::Error::msg)?;
    let result = praxis_actor::evaluate::evaluate_with_video(
        &config,
        args.checkpoint.as_deref(),
        args.episodes,
        args.seed,
        args.variant,
        args.video.as_deref(),
    )
    .map_err(anyhow::Error::msg)?;
    if let Some(dir) = &args.video {
        println!("videos: {} (episode-000.gif …)", dir.display());
    }
    println!(
        "{} epoch {} on {} {}: {} episodes, success {:.1}%, return {:.3}, length {:.1}",
        result.checkpoint,
        result.epoch,
        config.task,
        result.variant,
        result.episodes,
        100.0 * result.success_rate,
        result.mean_return,
        result.mean_length
    );
    println!("{}", serde_json::to_string(&result)?);
    Ok(())
}

/// Parses the command line and runs it.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Learner { run_dir, resume } => {
            init_tracing(cli.log_format, "info");
            praxis_learner::run::main(&run_dir, resume, Some(render_checkpoint)).map_err(Into::into)
        }
        Command::Actor { run_dir, actor_id, incarnation, resume } => {
            init_tracing(cli.log_format, "info");
            praxis_actor::rollout::main(&run_dir, actor_id, incarnation, resume).map(|_| ()).map_err(Into::into)
        }
        Command::Train(args) => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::train(args))
        }
        Command::Resume(args) => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::resume(args))
        }
        Command::Serve(args) => {
            init_tracing(cli.log_format, "info");
            runtime().block_on(client::serve(args))
        }
        Command::Hosts { server } => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::hosts(&server))
        }
        Command::Host(args) => {
            init_tracing(cli.log_format, "info");
            runtime().block_on(host::run(args))
        }
        Command::Status(run) => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::status(run))
        }
        Command::Watch(run) => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::watch(run))
        }
        Command::Stop(run) => {
            init_tracing(cli.log_format, "warn");
            runtime().block_on(client::stop(run))
        }
        Command::Demos(args) => {
            init_tracing(cli.log_format, "warn");
            demos::run(args).map(|_| ())
        }
        Command::Pretrain(args) => {
            init_tracing(cli.log_format, "warn");
            pretrain::run(&args).map(|_| ())
        }
        Command::ProbeRnd(args) => {
            init_tracing(cli.log_format, "warn");
            learn_bench::probe_rnd(args)
        }
        Command::Evaluate(args) => {
            init_tracing(cli.log_format, "warn");
            evaluate(args)
        }
        Command::Plot(args) => {
            init_tracing(cli.log_format, "warn");
            learn_bench::plot_runs(&args.runs, &args.out)
        }
        Command::DemosWorker(args) => {
            init_tracing(cli.log_format, "warn");
            demos::worker(args)
        }
        Command::Render(args) => {
            init_tracing(cli.log_format, "warn");
            render::run(args)
        }
        Command::Tasks => {
            print!("{}", render::tasks_table());
            Ok(())
        }
        Command::Machine => {
            println!("{}", machine::numeric_identity());
            Ok(())
        }
        Command::Bench(args) => {
            init_tracing(cli.log_format, "warn");
            bench::run(args)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("praxis: {e:#}");
            ExitCode::FAILURE
        }
    }
}
