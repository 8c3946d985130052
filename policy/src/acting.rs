//! The acting seam: what a frozen policy does on the actor side, one implementation per
//! acting shape — flat ([`crate::frozen::FlatActing`]), skill-based with one or several
//! resolutions ([`crate::hier::HierActing`]) and HiPPO's ([`crate::hippo::HippoActing`]).
//! A weight blob yields one ([`crate::frozen::from_blob`]); the actor's collection loop and
//! deterministic evaluation drive the same trait, so neither names an algorithm.
//!
//! K envs step in lockstep. At the first step of an env's segment the policy decides
//! ([`Acting::start`]: a skill, a resolution and its skill, or a period and a latent);
//! every step it acts on the whole batch ([`Acting::act`]); the segment ends after
//! [`Acting::segment_len`] steps or with its episode. One segment is one decision of the
//! high level, which is what the learner's temporally-abstract MDP counts.

use praxis_proto::config::{Family, RunConfig};
use praxis_proto::frame::{Aux, HippoAux};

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
