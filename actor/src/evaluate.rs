//! Deterministic evaluation of a run's checkpoint: N episodes of the run's task and
//! variant — or of another variant of the task, untrained on (zero-shot transfer, the HiPPO
//! paper's Table 1) — acting with the policy means, with seeds that never collide with
//! training's.

use std::path::Path;

use praxis_policy::checkpoint::{self, CheckpointPolicy};
use praxis_policy::rng::Rng;
use praxis_proto::config::{RunConfig, Variant};
pub use praxis_proto::report::Evaluation;

use crate::tasks::make_env_with;

/// Random-stream role of evaluation episodes.
const EVAL_STREAM: u64 = 0x4556_414c;

/// Evaluates `checkpoint_dir` (default: the run's latest) for `episodes` episodes on
/// `variant` (default: the run's).
pub fn evaluate(
    config: &RunConfig,
    checkpoint_dir: Option<&Path>,
    episodes: u32,
    seed: u64,
    variant: Option<Variant>,
) -> Result<Evaluation, String> {
    let task = config.task_info();
    let variant = variant.unwrap_or(config.variant);
    if !config.task.variants().contains(&variant) {
        return Err(format!("variant = {:?}: task {} has no such variant", variant.name(), config.task));
    }
    let dir = match checkpoint_dir {
        Some(dir) => dir.to_path_buf(),
        None => checkpoint::latest(&config.run_dir).map_err(|e| format!("run {}: no checkpoint ({e})", config.run_id))?,
    };
    let mut policy = CheckpointPolicy::load(&dir, task.obs_dim, task.act_dim, config.ppo.hidden as usize, config.segment_steps as usize)?;
    let (mut successes, mut return_sum, mut length_sum) = (0u32, 0.0f64, 0.0f64);
    for episode in 0..episodes {
        let env_seed = Rng::stream(seed, EVAL_STREAM, u64::from(episode) + 1).next_u64();
        let mut env = make_env_with(config.task, variant, &config.env, env_seed);
        let mut obs = vec![0.0; task.obs_dim];
        env.reset(&mut obs);
        policy.reset();
        let mut t = 0usize;
        loop {
            let action = policy.act(&obs);
            let outcome = env.step(&action, &mut obs).map_err(|e| e.to_string())?;
            return_sum += f64::from(outcome.reward);
            t += 1;
            if outcome.terminated || outcome.truncated {
                successes += u32::from(outcome.terminated);
                break;
            }
        }
        length_sum += t as f64;
    }
    let n = f64::from(episodes.max(1));
    Ok(Evaluation {
        checkpoint: dir.display().to_string(),
        epoch: policy.state.epoch,
        variant,
        episodes,
        success_rate: f64::from(successes) / n,
        mean_return: return_sum / n,
        mean_length: length_sum / n,
    })
}
