//! `praxis render`: a PNG strip of one episode (top and side views), scripted or from a
//! checkpoint, so people can look before they read.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use praxis_actor::env::Env;
use praxis_actor::render::{frame, strip};
use praxis_actor::scripted::Scripted;
use praxis_actor::tasks::{ManipulationEnv, TaskKind};
use praxis_policy::checkpoint::CheckpointPolicy;
use praxis_proto::config::{RunConfig, Task, Variant};

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A manipulation task: slippery_push, table_cleanup, pyramid_stack, complex_hook.
    #[arg(long, default_value = "slippery_push")]
    pub task: Task,
    #[arg(long, default_value = "source")]
    pub variant: Variant,
    /// `scripted`, or a checkpoint folder (runs/<id>/checkpoints/epoch-NNNNNN).
    #[arg(long, default_value = "scripted")]
    pub policy: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames in the strip, spread evenly over the episode.
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    #[arg(long, default_value = "render.png")]
    pub out: PathBuf,
}

enum Actor {
    Scripted(Scripted),
    Checkpoint(Box<CheckpointPolicy>),
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let kind = TaskKind::of(args.task).with_context(|| format!("--task {}: not a manipulation task (reach is not rendered)", args.task))?;
    let variant = args.variant;
    if args.frames == 0 {
        bail!("--frames 0: at least one frame");
    }
    let mut actor = if args.policy == "scripted" {
        Actor::Scripted(Scripted::new(kind, args.seed ^ 0x5eed))
    } else {
        let dir = PathBuf::from(&args.policy);
        let config = RunConfig::load(&dir.join("../..")).map_err(anyhow::Error::msg)?;
        if config.task != args.task {
            bail!("--policy {}: trained on task {}, not {}", args.policy, config.task, args.task);
        }
        // Flat or skill-based alike: the checkpoint's policy.blob is what its actors ran.
        let policy = CheckpointPolicy::load(&dir, kind.obs_dim(), 4, config.ppo.hidden as usize, config.segment_steps as usize)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("loading {}", dir.display()))?;
        Actor::Checkpoint(Box::new(policy))
    };
    let mut env = ManipulationEnv::new(kind, variant, args.seed);
    let mut obs = vec![0.0; kind.obs_dim()];
    env.reset(&mut obs);
    let mut frames = vec![frame(&env)];
    let mut snapshots = Vec::new();
    let mut outcome_text = "time limit";
    for _ in 0..env.params.max_steps {
        let action = match &mut actor {
            Actor::Scripted(controller) => controller.act(&env).to_vec(),
            Actor::Checkpoint(policy) => policy.act(&obs),
        };
        let outcome = env.step(&action, &mut obs)?;
        snapshots.push(frame(&env));
        if outcome.terminated {
            outcome_text = "success";
            break;
        }
        if outcome.truncated {
            break;
        }
    }
    let wanted = args.frames.saturating_sub(1).max(1);
    for i in 1..=wanted {
        let index = (i * snapshots.len()).div_ceil(wanted).saturating_sub(1).min(snapshots.len().saturating_sub(1));
        if let Some(snapshot) = snapshots.get(index) {
            frames.push(snapshot.clone());
        }
    }
    std::fs::write(&args.out, strip(&frames).to_png()).with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {} ({} frames, {} steps, {outcome_text})", args.out.display(), frames.len(), snapshots.len());
    Ok(())
}
