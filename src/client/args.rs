//! The flags of the commands [`super`] handles: `praxis train`, `resume`, `serve` and the
//! control commands that name a run.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Args;

/// Default address of `praxis serve` and of the client commands.
pub const DEFAULT_SERVER: &str = "127.0.0.1:50051";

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
    #[arg(long, help = help::presets())]
    pub preset: Option<String>,
    #[arg(long, help = help::tasks())]
    pub task: Option<praxis_proto::config::Task>,
    /// Task variant: source or downstream [default: the preset's; downstream for a
    /// hierarchical algo on a task that has it, else source].
    #[arg(long)]
    pub variant: Option<praxis_proto::config::Variant>,
    #[arg(long, help = help::algos())]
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
    /// Epochs to train [default: the preset's (500 for main_job), else 20].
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
    /// Also serve grpc.health.v1 alone, in plaintext, on this address (it tells only
    /// SERVING or NOT_SERVING): for probes that speak no TLS, as Kubernetes' grpc probes.
    #[arg(long, value_name = "ADDR")]
    pub health_bind: Option<SocketAddr>,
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
    /// MiB of learner memory the runs running at once may take together, by their
    /// estimated footprints (docs/usage.md); 0 = no cap [default: three quarters of the
    /// memory this server may use: its cgroup's limit, else the machine's].
    #[arg(long, value_name = "MIB")]
    pub max_memory_mb: Option<u64>,
    /// MiB of shared memory (/dev/shm) the runs running at once may take together, by
    /// their estimated footprints (an upper bound: a run touches less); 0 = no cap.
    #[arg(long, value_name = "MIB", default_value_t = 0)]
    pub max_shm_mb: u64,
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
pub struct RunRef {
    /// The run (for `status`: omit to list every run).
    pub run_id: Option<String>,
    /// The coordinator's address.
    #[arg(long, default_value = DEFAULT_SERVER)]
    pub server: String,
}

/// Help texts made from the registry, so they list every task, algo and preset it has.
mod help {
    use praxis_proto::config::{Algo, Task};
    use praxis_proto::registry::{MAIN_JOB, PRESETS};

    pub fn tasks() -> String {
        format!(
            "Task the actors simulate: {} [default: the preset's; {} for an algo that needs skills, else {}]",
            Task::names(),
            MAIN_JOB.task,
            praxis_proto::config::defaults::TASK
        )
    }

    pub fn algos() -> String {
        format!(
            "Learning algorithm: {} [default: the preset's; {} for a task with demonstrations, else {}]",
            Algo::names(),
            MAIN_JOB.algo,
            praxis_proto::config::defaults::ALGO
        )
    }

    pub fn presets() -> String {
        let presets: Vec<String> =
            PRESETS.iter().map(|p| format!("{} ({} {} {}, {} epochs: {})", p.name, p.task, p.variant, p.algo, p.epochs, p.doc)).collect();
        format!(
            "A named spec whose task, variant, algo and epochs fill what the flags leave out: {} [default: {} when neither --task nor --algo is given]",
            presets.join("; "),
            MAIN_JOB.name
        )
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn train_help_lists_every_task_algo_and_preset_of_the_registry() {
        let mut command = crate::Cli::command();
        let train = command.find_subcommand_mut("train").expect("a train command");
        let help = train.render_long_help().to_string();
        for algo in praxis_proto::config::Algo::ALL {
            assert!(help.contains(algo.name()), "--algo's help leaves out {algo}:\n{help}");
        }
        for task in praxis_proto::config::Task::ALL {
            assert!(help.contains(task.name()), "--task's help leaves out {task}");
        }
        for preset in praxis_proto::registry::PRESETS {
            assert!(help.contains(preset.name), "--preset's help leaves out {}", preset.name);
        }
    }
}
