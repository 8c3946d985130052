//! `praxis render`: a PNG strip of one episode (top and side views), scripted or from a
//! checkpoint, so people can look before they read.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use praxis_actor::env::Env;
use praxis_actor::render::{frame, strip};
use praxis_actor::scripted::Scripted;
use praxis_actor::tasks::ManipulationEnv;
use praxis_policy::checkpoint::CheckpointPolicy;
use praxis_proto::config::{EnvConfig, RunConfig, Task, Variant};

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A manipulation task (slippery_push, table_cleanup, pyramid_stack, complex_hook), or
    /// a Gather task, snake_gather or ant_gather (a top-down view of the arena).
    #[arg(long, default_value = "slippery_push")]
    pub task: Task,
    #[arg(long, default_value = "source")]
    pub variant: Variant,
    /// `scripted` (Gather: the snake's open-loop serpentine, the ant's trot), or a checkpoint folder
    /// (runs/<id>/checkpoints/epoch-NNNNNN).
    #[arg(long, default_value = "scripted")]
    pub policy: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames in the strip, spread evenly over the episode.
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    #[arg(long, default_value = "render.png")]
    pub out: PathBuf,
    /// Task constants, as in a run spec's `[env]` (`--set env.table_friction=0.5`); with a
    /// checkpoint, on top of its run's.
    #[arg(long = "set", value_name = "env.KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also write the episode as an animated GIF: one frame per step, at the task's
    /// control rate.
    #[arg(long, value_name = "FILE")]
    pub gif: Option<PathBuf>,
}

enum Actor {
    Scripted(Scripted),
    /// A Gather robot's open-loop gait: the snake's serpentine, the ant's trot.
    Gait(fn(u32) -> Vec<f32>),
    Checkpoint(Box<CheckpointPolicy>),
}

impl Actor {
    fn act(&mut self, t: u32, obs: &[f32], env: Option<&ManipulationEnv>) -> Vec<f32> {
        match (self, env) {
            (Actor::Scripted(controller), Some(env)) => controller.act(env).to_vec(),
            (Actor::Checkpoint(policy), _) => policy.act(obs),
            (Actor::Gait(gait), _) => gait(t),
            (Actor::Scripted(_), None) => unreachable!("a scripted controller acts on a manipulation env"),
        }
    }
}

/// A Gather episode's frames: every `GATHER_FRAME_EVERY`-th step (an episode is 8000
/// steps; a frame a step would be a GIF of hundreds of megabytes).
const GATHER_FRAME_EVERY: usize = 10;

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let kind = args.task;
    let gather = kind.info().reward == praxis_proto::registry::Reward::Gather;
    if !praxis_actor::tasks::is_manipulation(kind) && !gather {
        bail!("--task {kind}: neither a manipulation task nor a Gather task (reach is not rendered)");
    }
    let variant = args.variant;
    if args.frames == 0 {
        bail!("--frames 0: at least one frame");
    }
    if let Some(set) = args.sets.iter().find(|s| !s.trim_start().starts_with("env.")) {
        bail!("--set {set}: render takes only env.* keys");
    }
    let sets = crate::spec_file::load(None, &args.sets)?;
    let overrides = praxis_coordinator::spec::env_config(sets.env.as_ref(), args.task).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut run_env = praxis_proto::config::EnvConfig::default();
    let gait = praxis_actor::locomotion::with_robot(kind, GaitOf);
    let mut actor = if let (true, Some(gait)) = (args.policy == "scripted", gait) {
        Actor::Gait(gait)
    } else if args.policy == "scripted" {
        Actor::Scripted(Scripted::new(kind, args.seed ^ 0x5eed).map_err(anyhow::Error::msg)?)
    } else {
        let dir = PathBuf::from(&args.policy);
        let config = RunConfig::load(&dir.join("../..")).map_err(anyhow::Error::msg)?;
        if config.task != args.task {
            bail!("--policy {}: trained on task {}, not {}", args.policy, config.task, args.task);
        }
        run_env = config.env.clone();
        // Flat or skill-based alike: the checkpoint's policy.blob is what its actors ran.
        let policy =
            CheckpointPolicy::load(&dir, kind.info().obs_dim, kind.info().act_dim, config.policy_widths(), config.segment_steps as usize)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("loading {}", dir.display()))?;
        Actor::Checkpoint(Box::new(policy))
    };
    let env_config = run_env.overridden_by(&overrides);
    if env_config.repeat() > 1 {
        bail!("env.action_repeat = {}: render draws a frame per simulator step, of runs without action repeat", env_config.repeat());
    }
    let (first, snapshots, outcome_text, delay, per) = if gather {
        render_gather(&mut actor, kind, &env_config, args.seed)?
    } else {
        render_manipulation(&mut actor, kind, variant, &env_config, args.seed)?
    };
    let mut frames = vec![first];
    let wanted = args.frames.saturating_sub(1).max(1);
    for i in 1..=wanted {
        let index = (i * snapshots.len()).div_ceil(wanted).saturating_sub(1).min(snapshots.len().saturating_sub(1));
        if let Some(snapshot) = snapshots.get(index) {
            frames.push(snapshot.clone());
        }
    }
    std::fs::write(&args.out, strip(&frames).to_png()).with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(path) = &args.gif {
        let bytes = praxis_actor::render::gif(&snapshots, delay).map_err(anyhow::Error::msg)?;
        std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {} ({} frames, {per})", path.display(), snapshots.len());
    }
    println!("wrote {} ({} frames, {outcome_text})", args.out.display(), frames.len());
    Ok(())
}

/// A rendered episode: its first frame, the frames after it, how it ended, the GIF's
/// delay per frame (hundredths of a second) and how many steps a frame is.
type Rendered = (praxis_actor::render::Image, Vec<praxis_actor::render::Image>, String, u16, &'static str);

/// One manipulation episode, a frame a step, until success or the time limit.
fn render_manipulation(actor: &mut Actor, kind: Task, variant: Variant, env: &EnvConfig, seed: u64) -> anyhow::Result<Rendered> {
    let mut env = ManipulationEnv::with_env(kind, variant, env, seed).map_err(anyhow::Error::msg)?;
    let mut obs = vec![0.0; kind.info().obs_dim];
    env.reset(&mut obs);
    let first = frame(&env);
    let mut snapshots = Vec::new();
    let mut outcome = "time limit".to_string();
    for t in 0..env.params.max_steps {
        let action = actor.act(t, &obs, Some(&env));
        let step = env.step(&action, &mut obs)?;
        snapshots.push(frame(&env));
        if step.success() {
            outcome = "success".into();
            break;
        }
        if step.truncated() {
            break;
        }
    }
    outcome = format!("{} steps, {outcome}", snapshots.len());
    Ok((first, snapshots, outcome, env.params.gif_delay_cs(), "one per step"))
}

/// One Gather episode, a frame every [`GATHER_FRAME_EVERY`] steps, to its end.
fn render_gather(actor: &mut Actor, kind: Task, env: &EnvConfig, seed: u64) -> anyhow::Result<Rendered> {
    let mut env =
        praxis_actor::render::drawn_env(kind, Variant::Source, env, seed).map_err(anyhow::Error::msg)?.context("a Gather task")?;
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(&mut obs);
    let first = env.frame();
    let (mut snapshots, mut total, mut steps) = (Vec::new(), 0.0f64, 0u32);
    let end = loop {
        let action = actor.act(steps, &obs, None);
        let step = env.step(&action, &mut obs)?;
        steps += 1;
        total += f64::from(step.reward);
        if (steps as usize).is_multiple_of(GATHER_FRAME_EVERY) || step.ended() {
            snapshots.push(env.frame());
        }
        if let Some(end) = step.end {
            break end;
        }
    };
    let delay = (env.step_s() * 100.0 * GATHER_FRAME_EVERY as f32).round().max(1.0) as u16;
    Ok((first, snapshots, format!("{steps} steps, return {total}, {end:?}"), delay, "one every 10 steps"))
}

/// A Gather robot's open-loop gait, as a plain function.
struct GaitOf;

impl praxis_actor::locomotion::RobotVisitor for GaitOf {
    type Out = fn(u32) -> Vec<f32>;
    fn visit<R: praxis_actor::locomotion::Robot>(self) -> Self::Out {
        R::gait
    }
}

/// `praxis tasks`: every task and variant with the value of each `[env]` parameter (what a
/// run overrides with `--set env.KEY=VALUE`, or draws per episode from `[env.randomize]`).
pub fn tasks_table() -> String {
    use praxis_actor::tasks::Params;
    let mut out = String::from(
        "| task | variant | obs | max_steps | step_s | substeps | max_speed | table_friction | object_friction | object_density | object_half | ceiling | fingers_locked | obs_noise |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &task in Task::ALL.iter().filter(|&&t| t.info().reward != praxis_proto::registry::Reward::Gather) {
        let info = task.info();
        for &variant in task.variants() {
            match Params::of_task(task, variant) {
                Some(p) => {
                    out.push_str(&format!(
                        "| {task} | {variant} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                        info.obs_dim,
                        p.max_steps,
                        p.step_s,
                        p.substeps,
                        p.max_speed,
                        p.table_friction,
                        p.object_friction,
                        p.object_density,
                        p.object_half,
                        p.workspace_max.z,
                        p.fingers_locked,
                        p.obs_noise
                    ));
                }
                // Kinematic: of `[env]` only the action's speed and the observation noise.
                None => out.push_str(&format!(
                    "| {task} | {variant} | {} | {} | {} | {} | {} | — | — | — | — | {} | — | 0 |\n",
                    info.obs_dim,
                    info.max_episode_steps,
                    praxis_actor::reach::STEP_S,
                    praxis_actor::reach::SUBSTEPS,
                    praxis_actor::reach::MAX_SPEED,
                    praxis_actor::reach::WORKSPACE_MAX.z
                )),
            }
        }
    }
    out.push_str(
        "\n`[env]` (or `--set env.KEY=VALUE`) overrides any of them for a run; `[env.randomize]` \
         `KEY = [low, high]` draws table_friction, object_friction, object_density, object_half, \
         max_speed or obs_noise per episode from the episode's seed. The scene's structure (tilted tray, obstacles, \
         object shapes) is the variant's. reach, kinematic, takes only max_speed and obs_noise, without ranges.\n",
    );
    out.push_str(&gather_table());
    out
}

/// The Gather tasks' rows of `praxis tasks`: their robots' and arenas' `[env]` values.
fn gather_table() -> String {
    use praxis_actor::locomotion::{Robot, ant, gather_env, snake};
    fn row<R: Robot>() -> String {
        let env = gather_env::<R>(R::TASK, &EnvConfig::default(), 0).expect("a Gather task");
        let (p, g) = (env.physics(), env.params());
        let values = [
            R::TASK.info().obs_dim.to_string(),
            g.max_steps.to_string(),
            p.step_s.to_string(),
            p.substeps.to_string(),
            p.mass_scale.to_string(),
            p.inertia_scale.to_string(),
            p.joint_damping.to_string(),
            g.apples.to_string(),
            g.bombs.to_string(),
            g.activity_range.to_string(),
            g.obs_noise.to_string(),
            if R::FRICTION > 0.0 { p.friction.to_string() } else { "—".to_string() },
        ];
        format!("| {} | source | {} |\n", R::TASK, values.join(" | "))
    }
    format!(
        "\n| task | variant | obs | max_steps | step_s | substeps | mass_scale | inertia_scale | joint_damping | apples | bombs | activity_range | obs_noise | floor_friction |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n{}{}\
         \nThe Gather tasks take only these, and scaled_bodies and damped_joints (how many of the model's first bodies \
         and joints the scales and the damping change: all by default); `[env.randomize]` draws mass_scale, \
         inertia_scale, joint_damping, floor_friction or obs_noise per episode. The snake swims ({} links) and touches nothing, so it has no \
         friction; the ant ({} legs) walks on the floor.\n",
        row::<snake::Snake>(),
        row::<ant::Ant>(),
        snake::LINKS,
        ant::LEGS,
    )
}
