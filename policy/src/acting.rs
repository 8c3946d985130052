//! The acting seam: what a frozen policy does on the actor side, one implementation per
//! acting shape — flat ([`FlatActing`]), skill-based with one or several resolutions
//! ([`crate::hier::HierActing`]) and HiPPO's ([`crate::hippo::HippoActing`]). A weight
//! blob yields one ([`from_blob`]); the actor's collection loop and deterministic
//! evaluation drive the same trait, so neither names an algorithm.
//!
//! K envs step in lockstep. At the first step of an env's segment the policy decides
//! ([`Acting::start`]: a skill, a resolution and its skill, or a period and a latent);
//! every step it acts on the whole batch ([`Acting::act`]); the segment ends after
//! [`Acting::segment_len`] steps or with its episode. One segment is one decision of the
//! high level, which is what the learner's temporally-abstract MDP counts.

use praxis_proto::config::{Family, RunConfig};
use praxis_proto::frame::{Aux, HippoAux};
use praxis_proto::weights::Blob;

use crate::hier::{HierActing, HierActor};
use crate::hippo::{HippoActing, HippoActor};
use crate::math::gaussian_log_prob;
use crate::nets::InferencePolicy;
use crate::norm::ObsNormaliser;
use crate::rng::Rng;

/// One lockstep step of K envs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActStep {
    /// `[K, act]`: what each env executes (it clips to [−1, 1]).
    pub env_actions: Vec<f32>,
    /// `[K, act]`: the sample the learner's PPO learns from (the action, the residual â,
    /// the direct sample, or a_dec where nothing is learnt at the low level).
    pub recorded: Vec<f32>,
    /// `[K]`: log-density of the recorded sample.
    pub log_probs: Vec<f32>,
    /// `[K, aux_dim]`: the step's auxiliary values, as the segment layout records them.
    pub aux: Vec<f32>,
}

/// What a frozen policy does for K envs stepped in lockstep, on observations already
/// normalised with the statistics it was published with.
pub trait Acting: Send {
    /// Auxiliary floats per step (the segment layout's `aux_dim`).
    fn aux_dim(&self) -> usize;

    /// Decides for the envs `starting` (ascending), whose segments begin at this step;
    /// `obs` holds their rows `[starting.len(), obs]`. Draws from `rng` in row order.
    fn start(&mut self, obs: &[f32], starting: &[usize], rng: &mut Rng);

    /// Acts for every env on `obs` `[K, obs]`; `steps[i]` = steps of env i's open segment
    /// done. Draws from `rng` in env order.
    fn act(&mut self, obs: &[f32], steps: &[usize], rng: &mut Rng) -> ActStep;

    /// How many steps env `env`'s open segment lasts unless its episode ends first.
    fn segment_len(&self, env: usize) -> usize;

    /// Whether these weights fit the run's segment layout (`run`), else why not.
    fn fits(&self, run: &RunShape) -> Result<(), String>;
}

/// What a run fixes about its segments before any weights exist: its acting shape and
/// the widths its segment layout records (read from the run's config and skills file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunShape {
    /// Segments of `segment_steps` primitive actions.
    Flat { segment_steps: usize },
    /// One skill per segment: its code (z, or z ⊕ one-hot(c) over `horizons`).
    Skill { aux: Aux, horizons: Vec<usize>, segment_steps: usize },
    /// One commitment per segment, of at most `segment_steps` steps.
    Hippo { aux: HippoAux, segment_steps: usize },
}

impl RunShape {
    /// The shape of `config`'s run; the skills file is read where the shape needs it.
    pub fn of(config: &RunConfig) -> Result<Self, String> {
        let task = config.task_info();
        let segment_steps = config.segment_steps as usize;
        let meta = || praxis_proto::skills::SkillsFile::read(&config.skills).map(|f| f.meta);
        Ok(match config.algo.family() {
            Family::Flat => Self::Flat { segment_steps },
            Family::Skill => {
                let meta = meta()?;
                Self::Skill {
                    aux: Aux { latent: meta.latent_dim + meta.horizons.len(), act: task.act_dim },
                    horizons: meta.horizons,
                    segment_steps,
                }
            }
            Family::Hippo => {
                let latent = if config.hippo.latents > 0 { config.hippo.latents as usize } else { meta()?.latent_dim };
                Self::Hippo { aux: HippoAux { latent }, segment_steps }
            }
        })
    }

    /// Auxiliary floats per step of the run's segments.
    pub fn aux_dim(&self) -> usize {
        match self {
            Self::Flat { .. } => 0,
            Self::Skill { aux, .. } => aux.dim(),
            Self::Hippo { aux, .. } => aux.dim(),
        }
    }

    /// The most steps of one segment.
    pub fn segment_steps(&self) -> usize {
        match *self {
            Self::Flat { segment_steps } | Self::Skill { segment_steps, .. } | Self::Hippo { segment_steps, .. } => segment_steps,
        }
    }
}

/// The acting policy of a weight blob for `envs` envs, with the observation statistics it
/// was published with: skill-based when the blob has a `hier` section, HiPPO's with a
/// `hippo` section, flat otherwise. `hidden` is a flat policy's width (`ppo.hidden`),
/// `segment_steps` the run's (a flat segment's length, a one-resolution skill's H);
/// `deterministic` acts with the means and modes (evaluation).
pub fn from_blob(
    blob: &Blob<'_>,
    obs_dim: usize,
    act_dim: usize,
    hidden: usize,
    segment_steps: usize,
    envs: usize,
    deterministic: bool,
) -> Result<(Box<dyn Acting>, ObsNormaliser), String> {
    let normaliser =
        ObsNormaliser::from_bytes(blob.section("obs_norm").map_err(|e| e.to_string())?, obs_dim).map_err(|e| format!("obs_norm: {e}"))?;
    let segment_steps = segment_steps.max(1);
    let acting: Box<dyn Acting> = if blob.section("hier").is_ok() {
        let mut actor = HierActor::from_blob(blob, obs_dim, act_dim)?;
        actor.deterministic = deterministic;
        Box::new(HierActing::new(actor, envs, segment_steps))
    } else if blob.section("hippo").is_ok() {
        let mut actor = HippoActor::from_blob(blob, obs_dim, act_dim)?;
        actor.deterministic = deterministic;
        Box::new(HippoActing::new(actor, envs))
    } else {
        let mut policy = InferencePolicy::new(obs_dim, act_dim, hidden);
        policy.load(blob.section("policy").map_err(|e| e.to_string())?).map_err(|e| format!("policy: {e}"))?;
        Box::new(FlatActing { policy, act_dim, segment_steps, deterministic })
    };
    Ok((acting, normaliser))
}

/// A flat Gaussian policy on primitive actions: a ~ N(μ(s), σ²), segments of
/// `segment_steps` steps.
pub struct FlatActing {
    policy: InferencePolicy,
    act_dim: usize,
    segment_steps: usize,
    deterministic: bool,
}

impl Acting for FlatActing {
    fn aux_dim(&self) -> usize {
        0
    }

    fn start(&mut self, _obs: &[f32], _starting: &[usize], _rng: &mut Rng) {}

    fn act(&mut self, obs: &[f32], steps: &[usize], rng: &mut Rng) -> ActStep {
        let ad = self.act_dim;
        let means = self.policy.mean(obs);
        if self.deterministic {
            return ActStep { env_actions: means.clone(), recorded: means, log_probs: vec![0.0; steps.len()], aux: Vec::new() };
        }
        let log_std = self.policy.log_std();
        let mut out =
            ActStep { env_actions: Vec::with_capacity(means.len()), log_probs: Vec::with_capacity(steps.len()), ..Default::default() };
        for mean in means.chunks_exact(ad) {
            let start = out.env_actions.len();
            for d in 0..ad {
                out.env_actions.push(mean[d] + log_std[d].exp() * rng.normal() as f32);
            }
            out.log_probs.push(gaussian_log_prob(&out.env_actions[start..], mean, log_std) as f32);
        }
        out.recorded.clone_from(&out.env_actions);
        out
    }

    fn segment_len(&self, _env: usize) -> usize {
        self.segment_steps
    }

    fn fits(&self, run: &RunShape) -> Result<(), String> {
        match run {
            RunShape::Flat { .. } => Ok(()),
            other => Err(format!("flat weights for a run whose segments are {other:?}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> FlatActing {
        FlatActing { policy: InferencePolicy::new(3, 2, 8), act_dim: 2, segment_steps: 5, deterministic: false }
    }

    #[test]
    fn flat_acting_samples_around_the_mean_and_records_what_it_executes() {
        let obs = [0.1, -0.2, 0.3, 1.0, 0.5, -1.0];
        let mut acting = flat();
        let means = acting.policy.mean(&obs);
        let log_std = acting.policy.log_std().to_vec();
        let (mut rng, mut reference) = (Rng::new(9), Rng::new(9));
        acting.start(&obs, &[0, 1], &mut rng);
        let step = acting.act(&obs, &[0, 0], &mut rng);
        // The plain reference: env by env, dimension by dimension, μ + σ·ε.
        let want: Vec<f32> = (0..4).map(|i| means[i] + log_std[i % 2].exp() * reference.normal() as f32).collect();
        assert_eq!(step.env_actions, want);
        assert_eq!(step.recorded, step.env_actions);
        for env in 0..2 {
            let (a, m) = (&want[env * 2..env * 2 + 2], &means[env * 2..env * 2 + 2]);
            assert_eq!(step.log_probs[env], gaussian_log_prob(a, m, &log_std) as f32);
        }
        assert!(step.aux.is_empty() && acting.aux_dim() == 0 && acting.segment_len(1) == 5);
        assert_eq!(rng.state(), reference.state(), "start draws nothing for a flat policy");
        acting.deterministic = true;
        let step = acting.act(&obs, &[0, 0], &mut rng);
        assert_eq!(step.env_actions, means);
        assert_eq!(rng.state(), reference.state(), "the deterministic policy draws nothing");
    }

    #[test]
    fn weights_must_fit_the_run_shape() {
        let acting = flat();
        acting.fits(&RunShape::Flat { segment_steps: 5 }).unwrap();
        let skill = RunShape::Skill { aux: Aux { latent: 4, act: 2 }, horizons: Vec::new(), segment_steps: 10 };
        let err = acting.fits(&skill).unwrap_err();
        assert!(err.starts_with("flat weights for a run whose segments are Skill"), "{err}");
        assert_eq!((skill.aux_dim(), skill.segment_steps()), (4 + 2 + 3, 10));
        assert_eq!(RunShape::Hippo { aux: HippoAux { latent: 6 }, segment_steps: 15 }.aux_dim(), 8);
    }
}
