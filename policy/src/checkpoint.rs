//! Reading a checkpoint for what it acts: `<run_dir>/checkpoints/epoch-NNNNNN/` holds, next
//! to the learner's networks and optimizers, `state.json` (epoch, step count, RNG and
//! normalisation state) and `policy.blob` — the weight blob the learner broadcast after
//! that epoch's update, exactly what its actors ran next. Evaluation and rendering build
//! the policy from that blob, with no learner, optimizer or autodiff device.

use std::path::Path;

use praxis_proto::weights::Blob;

use crate::hier::HierActor;
use crate::hippo::HippoActor;
use crate::nets::InferencePolicy;
use crate::norm::ObsNormaliser;
use crate::rng::Rng;

pub use praxis_proto::checkpoint::{POLICY_FILE, State, latest, read_state};

/// The frozen policy of one weight blob: flat, skill-based, or HiPPO's.
pub enum Policy {
    Flat(Box<InferencePolicy>),
    Hier(Box<HierActor>),
    Hippo(Box<HippoActor>),
}

impl Policy {
    /// Builds the policy of a blob's sections, with the observation statistics it was
    /// published with; a blob with a `hier` section is skill-based, one with a `hippo`
    /// section HiPPO's. `hidden` is the width
    /// of a flat policy (`ppo.hidden`).
    pub fn from_blob(blob: &Blob<'_>, obs_dim: usize, act_dim: usize, hidden: usize) -> Result<(Self, ObsNormaliser), String> {
        let normaliser = ObsNormaliser::from_bytes(blob.section("obs_norm").map_err(|e| e.to_string())?, obs_dim)
            .map_err(|e| format!("obs_norm: {e}"))?;
        let policy = if blob.section("hier").is_ok() {
            Self::Hier(Box::new(HierActor::from_blob(blob, obs_dim, act_dim)?))
        } else if blob.section("hippo").is_ok() {
            Self::Hippo(Box::new(HippoActor::from_blob(blob, obs_dim, act_dim)?))
        } else {
            let mut policy = InferencePolicy::new(obs_dim, act_dim, hidden);
            policy.load(blob.section("policy").map_err(|e| e.to_string())?).map_err(|e| format!("policy: {e}"))?;
            Self::Flat(Box::new(policy))
        };
        Ok((policy, normaliser))
    }
}

/// A checkpoint's policy acting deterministically — the flat policy's mean, the
/// hierarchical policy with z = μ_h(s) (and the most probable resolution) at every skill's
/// start and its low level's mean, or
/// HiPPO's with the manager's mode and the skill's mean over periods drawn from a stream
/// seeded 0 (the period is the policy's structure, not its exploration) —
/// on raw observations, normalised with the statistics the policy was published with.
pub struct CheckpointPolicy {
    policy: Policy,
    normaliser: ObsNormaliser,
    pub state: State,
    obs_dim: usize,
    horizon: usize,
    /// The current skill (code) or latent.
    z: Vec<f32>,
    /// The current skill's horizon (hippo: the commitment's period) and the steps of it done.
    period: u32,
    count: usize,
    rng: Rng,
}

impl CheckpointPolicy {
    /// Loads `checkpoint_dir` for a task of these dimensions; `hidden` is the run's
    /// `ppo.hidden`, `horizon` its `segment_steps` (the skill horizon of skill-based runs).
    pub fn load(checkpoint_dir: &Path, obs_dim: usize, act_dim: usize, hidden: usize, horizon: usize) -> Result<Self, String> {
        let state = read_state(checkpoint_dir).map_err(|e| format!("{}: {e}", checkpoint_dir.join("state.json").display()))?;
        let path = checkpoint_dir.join(POLICY_FILE);
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let blob = Blob::parse(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        let (mut policy, normaliser) =
            Policy::from_blob(&blob, obs_dim, act_dim, hidden).map_err(|e| format!("{}: {e}", path.display()))?;
        match &mut policy {
            Policy::Hier(actor) => actor.deterministic = true,
            Policy::Hippo(actor) => actor.deterministic = true,
            Policy::Flat(_) => {}
        }
        let horizon = horizon.max(1);
        Ok(Self { policy, normaliser, state, obs_dim, horizon, z: Vec::new(), period: 0, count: 0, rng: Rng::new(0) })
    }

    /// Starts a new episode (the next step picks a new skill).
    pub fn reset(&mut self) {
        (self.period, self.count) = (0, 0);
    }

    /// The action for one raw observation `[obs_dim]`.
    pub fn act(&mut self, obs: &[f32]) -> Vec<f32> {
        debug_assert_eq!(obs.len(), self.obs_dim);
        let mut normalised = obs.to_vec();
        self.normaliser.apply(&mut normalised);
        match &self.policy {
            Policy::Flat(policy) => policy.mean(&normalised),
            Policy::Hier(actor) => {
                // A new skill when the current one has run its horizon (the chosen
                // resolution's, with several).
                if self.count as u32 >= self.period {
                    self.z = actor.sample_skills(&normalised, &mut self.rng).0;
                    self.period = actor.spec.horizon_of(&self.z).unwrap_or(self.horizon) as u32;
                    self.count = 0;
                }
                self.count += 1;
                actor.step(&normalised, &self.z, &mut self.rng).env_actions
            }
            Policy::Hippo(actor) => {
                if self.count as u32 >= self.period {
                    self.period = actor.spec.draw_period(&mut self.rng);
                    self.count = 0;
                    self.z = actor.decide(&normalised, &[self.period], &mut self.rng).z;
                }
                let t_rem = crate::hippo::time_remaining(self.period, self.count, actor.spec.longest_period());
                self.count += 1;
                actor.step(&normalised, &self.z, &[t_rem], &mut self.rng).0
            }
        }
    }
}
