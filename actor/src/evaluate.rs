//! Deterministic evaluation of a run's checkpoint: N episodes of the run's task and
//! variant, acting with the policy means, with seeds that never collide with training's.

use std::path::Path;

use praxis_learner::checkpoint::{self, CheckpointPolicy};
use praxis_learner::hier::{HierActor, HierLearner};
use praxis_learner::norm::ObsNormaliser;
use praxis_learner::rng::Rng;
use praxis_proto::config::{RunConfig, is_hierarchical};
use praxis_proto::weights::{Blob, encode_blob};
use serde::Serialize;

use crate::rollout::make_env;

/// Random-stream role of evaluation episodes.
const EVAL_STREAM: u64 = 0x4556_414c;

/// What an evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    pub checkpoint: String,
    pub epoch: u32,
    pub episodes: u32,
    pub success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
}

enum Policy {
    Flat(Box<CheckpointPolicy>),
    /// The skill-based policy and the skills' frozen observation statistics.
    Hier(Box<HierActor>, ObsNormaliser),
}

/// Evaluates `checkpoint_dir` (default: the run's latest) for `episodes` episodes.
pub fn evaluate(config: &RunConfig, checkpoint_dir: Option<&Path>, episodes: u32, seed: u64) -> Result<Evaluation, String> {
    let task = config.task_info().ok_or_else(|| format!("task {:?} is unknown", config.task))?;
    let dir = match checkpoint_dir {
        Some(dir) => dir.to_path_buf(),
        None => checkpoint::latest(&config.run_dir).map_err(|e| format!("run {}: no checkpoint ({e})", config.run_id))?,
    };
    let state = checkpoint::read_state(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let policy = if is_hierarchical(&config.algo) {
        let device = burn::tensor::Device::flex().autodiff();
        let mut learner = HierLearner::new(config, &device)?;
        learner.restore_networks(&dir)?;
        let mut sections = learner.sections(state.total_env_steps).map_err(|e| e.to_string())?;
        sections.push(("obs_norm".into(), learner.normaliser().to_bytes()));
        let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        let blob = encode_blob(&refs);
        let mut actor = HierActor::from_blob(&Blob::parse(&blob).map_err(|e| e.to_string())?, task.obs_dim, task.act_dim)?;
        actor.deterministic = true;
        Policy::Hier(Box::new(actor), learner.normaliser().clone())
    } else {
        let policy = CheckpointPolicy::load(&dir, task.obs_dim, task.act_dim, config.ppo.hidden as usize)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        Policy::Flat(Box::new(policy))
    };
    let mut rng = Rng::stream(seed, EVAL_STREAM, 0);
    let (mut successes, mut return_sum, mut length_sum) = (0u32, 0.0f64, 0.0f64);
    for episode in 0..episodes {
        let env_seed = Rng::stream(seed, EVAL_STREAM, u64::from(episode) + 1).next_u64();
        let mut env = make_env(&config.task, &config.variant, env_seed).map_err(|e| e.to_string())?;
        let mut obs = vec![0.0; task.obs_dim];
        env.reset(&mut obs);
        let mut z = Vec::new();
        let mut t = 0usize;
        loop {
            let action = match &policy {
                Policy::Flat(policy) => policy.act(&obs),
                Policy::Hier(actor, normaliser) => {
                    let mut normalised = obs.clone();
                    normaliser.apply(&mut normalised);
                    if t.is_multiple_of(config.segment_steps as usize) {
                        z = actor.sample_skills(&normalised, &mut rng).0;
                    }
                    actor.step(&normalised, &z, &mut rng).env_actions
                }
            };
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
        epoch: state.epoch,
        episodes,
        success_rate: f64::from(successes) / n,
        mean_return: return_sum / n,
        mean_length: length_sum / n,
    })
}
