//! Flat PPO on the env's own MDP (`ppo`), and PPO continuing a behaviour-cloned policy
//! (`ppo_bc`, and every flat algo that takes a skills file): one Gaussian actor–critic over
//! the task's actions, observations normalised with running statistics frozen within an
//! epoch (a cloned policy keeps the statistics it was cloned on).
//!
//! Checkpoint records: `model.bpk`, `optimizer.bpk` and `flat.json` (the normaliser).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::Device;
use praxis_proto::config::{Algo, RunConfig, TaskInfo};
use praxis_proto::frame::Segment;

use super::{Algorithm, EpochUpdate, NormaliserRecord, Record, load_record, optimizer_bytes, read_json};
use crate::error::{AlgoError, SkillsError};
use crate::math;
use crate::nets::{self, ActorCritic, NetError, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::ppo::{self, Batch};
use crate::rng::Rng;
use crate::trajectory::{self, EpisodeTracker, Piece};

pub struct Flat {
    config: RunConfig,
    task: TaskInfo,
    device: Device,
    /// Present between updates (an update consumes and returns it).
    model: Option<ActorCritic>,
    optimizer: ModuleOptimizer,
    normaliser: ObsNormaliser,
    /// Whether the policy started as the skills file's clone, whose statistics stay frozen.
    cloned: bool,
}

/// The flat PPO batch of an epoch's pieces: observations normalised with the epoch's
/// frozen statistics, values from `value` (normalised observations `[n, obs_dim]` → `[n]`),
/// and GAE per piece. A piece that ends in a termination bootstraps with 0; one cut by a
/// time limit, the end of the epoch or a gap bootstraps with V of its `bootstrap_obs`.
/// Returns the batch and the raw (unnormalised) observations, for the statistics update.
pub fn flat_batch(
    pieces: Vec<Piece>,
    task: TaskInfo,
    normaliser: &ObsNormaliser,
    value: impl Fn(&[f32]) -> Vec<f32>,
    gamma: f32,
    lambda: f32,
) -> (Batch, Vec<f32>) {
    let mut raw_obs = Vec::new();
    let mut bootstrap_obs = Vec::new();
    for piece in &pieces {
        raw_obs.extend_from_slice(&piece.obs);
        if let Some(obs) = &piece.bootstrap_obs {
            bootstrap_obs.extend_from_slice(obs);
        }
    }
    let mut obs = raw_obs.clone();
    normaliser.apply(&mut obs);
    normaliser.apply(&mut bootstrap_obs);
    let values = value(&obs);
    let bootstrap_values = value(&bootstrap_obs);
    let mut batch = Batch { obs_dim: task.obs_dim, act_dim: task.act_dim, ..Default::default() };
    let (mut offset, mut next_bootstrap) = (0, 0);
    for piece in pieces {
        let steps = piece.steps();
        let piece_values = &values[offset..offset + steps];
        let bootstrap = if piece.bootstrap_obs.is_some() {
            next_bootstrap += 1;
            bootstrap_values[next_bootstrap - 1]
        } else {
            0.0
        };
        let (advantages, returns) = math::gae(&piece.rewards, piece_values, bootstrap, gamma, lambda);
        batch.advantages.extend(advantages);
        batch.returns.extend(returns);
        batch.values.extend_from_slice(piece_values);
        batch.actions.extend(piece.actions);
        batch.log_probs.extend(piece.log_probs);
        offset += steps;
    }
    batch.obs = obs;
    (batch, raw_obs)
}

impl Flat {
    /// A fresh actor–critic (`ppo`) with running observation statistics, or, for an algo
    /// that takes a skills file, the file's behaviour-cloned policy of the task with the
    /// dataset's observation statistics it was trained on, frozen (`ppo_bc`).
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, AlgoError> {
        let file = if config.needs_skills() {
            Some(praxis_proto::skills::SkillsFile::read(&config.skills).map_err(SkillsError::File)?)
        } else {
            None
        };
        Self::with_skills(config, device, file.as_ref())
    }

    /// [`Flat::new`] from the run's skills file, read already (`None` for an algo that
    /// takes none).
    pub fn with_skills(config: &RunConfig, device: &Device, file: Option<&praxis_proto::skills::SkillsFile>) -> Result<Self, AlgoError> {
        let task = config.task_info();
        let (policy_widths, value_width) = config.flat_widths();
        let mut model = ActorCritic::with_widths(task.obs_dim, task.act_dim, policy_widths, value_width, device);
        let mut normaliser = ObsNormaliser::new(task.obs_dim);
        let cloned = file.is_some();
        if let Some(file) = file {
            let bc = if config.algo.info().learns_from == praxis_proto::registry::LearnsFrom::DaggerClone {
                crate::skills::load_bc_dagger(file, config.task, device)?
            } else {
                crate::skills::load_bc(file, config.task, device)?
            };
            let bc_width = crate::skills::BC_HIDDEN;
            if let Some((field, width)) =
                [("ppo.hidden", policy_widths[0]), ("ppo.second_hidden", policy_widths[1])].into_iter().find(|&(_, w)| w != bc_width)
            {
                return Err(AlgoError::Config(format!("{field} = {width}: {} continues a {bc_width}-wide BC policy", config.algo)));
            }
            model.policy = bc;
            let section = |reason: String| SkillsError::Section { section: "obs_norm".into(), reason };
            let stats = file.section("obs_norm").map_err(section)?;
            normaliser = ObsNormaliser::from_bytes(stats, task.obs_dim).map_err(|e| section(e.to_string()))?;
        }
        // Every weight drawn now, in one order (the data-parallel update copies the model).
        nets::materialize(&model);
        Ok(Self {
            config: config.clone(),
            task,
            device: device.clone(),
            model: Some(model),
            optimizer: AdamConfig::new().with_epsilon(1e-5).init(),
            normaliser,
            cloned,
        })
    }

    /// The observation statistics the policy reads its inputs with.
    pub fn normaliser(&self) -> &ObsNormaliser {
        &self.normaliser
    }

    /// One epoch's update, with an algorithm's extra loss term when given (its mean is
    /// reported as `losses/<its name>`: DAPG's `bc_loss`).
    pub fn update_with(
        &mut self,
        segments: Vec<Segment>,
        tracker: &mut EpisodeTracker,
        rng: &mut Rng,
        extra: Option<&mut dyn ppo::LossTerm>,
    ) -> EpochUpdate {
        // Rebuild trajectories, normalise with the epoch's frozen statistics, GAE per piece
        // (bootstrapping truncations and epoch cuts).
        let (pieces, ends) = trajectory::rebuild(segments);
        let episodes = tracker.add_epoch(&pieces, &ends);
        let (gamma, lambda) = (self.config.ppo.gamma as f32, self.config.ppo.gae_lambda as f32);
        let (batch, raw_obs) = flat_batch(pieces, self.task, &self.normaliser, |obs| self.values(obs), gamma, lambda);
        let model = self.model.take().expect("the model should be present before the update");
        let options = ppo::Options { extra, ..ppo::Options::of(&self.config.ppo, self.config.update_threads()) };
        let (model, stats) = ppo::update_with(model, &mut self.optimizer, &batch, &self.config.ppo, options, rng, &self.device);
        self.model = Some(model);
        // A cloned policy was cloned on the dataset's statistics: they stay frozen, as for
        // every skill-based run (tracking the run's own moved its inputs under it;
        // docs/defaults.md).
        if !self.cloned {
            self.normaliser.update(&raw_obs);
        }
        let mut scalars = BTreeMap::new();
        stats.scalars(&mut scalars);
        if let Some((name, value)) = stats.extra {
            scalars.insert(format!("losses/{name}"), value);
        }
        let log_std = to_vec(self.model().policy.log_std.val());
        scalars.insert("policy/log_std_mean".into(), log_std.iter().map(|&v| f64::from(v)).sum::<f64>() / log_std.len() as f64);
        EpochUpdate { scalars, episodes, histograms: BTreeMap::new() }
    }

    fn model(&self) -> &ActorCritic {
        self.model.as_ref().expect("the model should be present between updates")
    }

    /// Values of normalised observations `[n, obs_dim]`, without building a graph.
    fn values(&self, obs: &[f32]) -> Vec<f32> {
        if obs.is_empty() {
            return Vec::new();
        }
        let inner = self.device.clone().inner();
        let n = obs.len() / self.task.obs_dim;
        to_vec(self.model().valid().value(tensor2(obs.to_vec(), n, self.task.obs_dim, &inner)))
    }
}

impl Algorithm for Flat {
    fn aux_dim(&self) -> usize {
        0
    }

    fn sections(&self, _total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        Ok(vec![("policy".into(), nets::to_bytes(&self.model().policy)?), ("obs_norm".into(), self.normaliser.to_bytes())])
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        self.update_with(segments, tracker, rng, None)
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        // The flat learner's own state is its normaliser.
        let state = NormaliserRecord::of(&self.normaliser);
        Ok(vec![
            ("model.bpk".into(), nets::to_bytes(self.model())?),
            ("optimizer.bpk".into(), optimizer_bytes(&self.optimizer)?),
            ("flat.json".into(), serde_json::to_vec_pretty(&state).expect("the flat state should serialise")),
        ])
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let state: NormaliserRecord = read_json(dir, "flat.json")?;
        let normaliser = state.restore(dir, "flat.json", self.task.obs_dim)?;
        let model = self.model.take().expect("the model should be present between updates");
        let model = load_record(model, dir, "model")?;
        self.model = Some(model);
        let optimizer = std::mem::replace(&mut self.optimizer, AdamConfig::new().init());
        self.optimizer = crate::checkpoint::read_optimizer(dir, "optimizer", optimizer)?;
        self.normaliser = normaliser;
        Ok(())
    }
}

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::Ppo, Algo::PpoBc, Algo::PpoBcDagger];

/// The learner of a run of one of [`ALGOS`].
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn super::Algorithm>, AlgoError> {
    Ok(Box::new(Flat::new(config, device)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use praxis_proto::config::Task;
    use praxis_proto::frame::{EPOCH_CUT, SUCCESS, TERMINATED};

    /// A segment of `steps` steps of a 2-dimensional task whose observations start at `base`.
    fn segment(env_id: u32, episode_id: u64, steps: usize, flags: u16, base: f32) -> Segment {
        Segment {
            policy_version: 1,
            actor_id: 0,
            env_id,
            episode_id,
            segment_index: 0,
            flags,
            obs: (0..2 * steps).map(|i| base + i as f32 * 0.25).collect(),
            actions: vec![0.5; steps],
            log_probs: vec![-0.7; steps],
            rewards: (0..steps).map(|i| if flags & TERMINATED != 0 && i + 1 == steps { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![base + 3.0, base - 1.0],
        }
    }

    /// Plain GAE: δ_t = r_t + γ V_{t+1} − V_t, A_t = δ_t + γλ A_{t+1}, V_T = `bootstrap`.
    fn reference_gae(rewards: &[f32], values: &[f32], bootstrap: f32, gamma: f32, lambda: f32) -> Vec<f32> {
        let mut advantages = vec![0.0; rewards.len()];
        let mut next = 0.0;
        for t in (0..rewards.len()).rev() {
            let next_value = if t + 1 == rewards.len() { bootstrap } else { values[t + 1] };
            next = rewards[t] + gamma * next_value - values[t] + gamma * lambda * next;
            advantages[t] = next;
        }
        advantages
    }

    /// `ppo_bc` keeps the statistics its policy was cloned on; `ppo` tracks its own.
    #[test]
    fn ppo_bc_keeps_the_datasets_observation_statistics_and_ppo_tracks_its_own() {
        use crate::algo::skill::tests::{run_config, skills_file, tempdir};
        let dir = tempdir::Dir::new("flat-bc");
        let skills = skills_file(&dir.0);
        let file = praxis_proto::skills::SkillsFile::read(&skills).unwrap();
        let dataset = ObsNormaliser::from_bytes(file.section("obs_norm").unwrap(), 25).unwrap();
        // One 8-step episode that succeeds, its observations far from the dataset's.
        let steps = 8;
        let segment = Segment {
            policy_version: 1,
            actor_id: 0,
            env_id: 0,
            episode_id: 1,
            segment_index: 0,
            flags: TERMINATED | SUCCESS,
            obs: (0..steps * 25).map(|i| 4.0 + (i % 7) as f32).collect(),
            actions: vec![0.1; steps * 4],
            log_probs: vec![-3.0; steps],
            rewards: (0..steps).map(|t| if t + 1 == steps { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![4.0; 25],
        };
        for algo in [Algo::PpoBc, Algo::Ppo] {
            let config = run_config(algo, skills.clone(), &dir.0);
            config.validate().unwrap();
            let device = Device::flex().autodiff();
            let mut flat = Flat::new(&config, &device).unwrap();
            let before = flat.normaliser.clone();
            flat.update(vec![segment.clone()], &mut EpisodeTracker::default(), &mut Rng::new(1));
            if algo == Algo::PpoBc {
                assert_eq!(before, dataset, "ppo_bc starts from the dataset's statistics");
                assert_eq!(flat.normaliser, dataset, "and keeps them");
            } else {
                assert!(flat.normaliser.count > before.count + 7.0 && flat.normaliser.mean[0] > 1.0, "{:?}", flat.normaliser);
            }
        }
    }

    #[test]
    fn the_flat_batch_bootstraps_an_epoch_cut_from_its_next_observation_and_a_termination_with_zero() {
        let task = TaskInfo { obs_dim: 2, act_dim: 1, ..Task::Reach.info() };
        let normaliser = ObsNormaliser { mean: vec![1.0, 0.0], var: vec![4.0, 1.0], count: 10.0 };
        // Env 0: an episode that succeeds after 3 steps. Env 1: one the epoch cuts after 2.
        let segments = vec![segment(1, 5, 2, EPOCH_CUT, 2.0), segment(0, 4, 3, TERMINATED | SUCCESS, 0.0)];
        let (pieces, _) = trajectory::rebuild(segments.clone());
        let value = |obs: &[f32]| -> Vec<f32> { obs.chunks(2).map(|o| o[0] + 2.0 * o[1] + 0.5).collect() };
        let (gamma, lambda) = (0.9, 0.8);
        let (batch, raw_obs) = flat_batch(pieces, task, &normaliser, value, gamma, lambda);

        // The reference, piece by piece in the rebuilt order (env 0 first).
        let normalised = |obs: &[f32]| {
            let mut out = obs.to_vec();
            normaliser.apply(&mut out);
            out
        };
        let (done, cut) = (&segments[1], &segments[0]);
        let done_values = value(&normalised(&done.obs));
        let cut_values = value(&normalised(&cut.obs));
        let cut_bootstrap = value(&normalised(&cut.next_obs))[0];
        assert!(cut_bootstrap.abs() > 0.1, "the test needs a bootstrap value that is not 0: {cut_bootstrap}");
        let expected: Vec<f32> = reference_gae(&done.rewards, &done_values, 0.0, gamma, lambda)
            .into_iter()
            .chain(reference_gae(&cut.rewards, &cut_values, cut_bootstrap, gamma, lambda))
            .collect();
        assert_eq!(batch.len(), 5);
        assert_eq!(batch.advantages.len(), expected.len());
        for (got, want) in batch.advantages.iter().zip(&expected) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {expected:?}", batch.advantages);
        }
        let values: Vec<f32> = done_values.iter().chain(&cut_values).copied().collect();
        for ((ret, adv), v) in batch.returns.iter().zip(&batch.advantages).zip(&values) {
            assert!((ret - (adv + v)).abs() < 1e-5, "returns are advantages plus values");
        }
        assert_eq!(batch.values, values);
        assert_eq!(raw_obs, [done.obs.clone(), cut.obs.clone()].concat(), "raw observations, for the statistics");
        assert_eq!(batch.obs, normalised(&raw_obs));
        assert_eq!((batch.obs_dim, batch.act_dim), (2, 1));
    }

    /// Per-layer widths: the learner builds the policy (first, second) and the value MLP
    /// as set, and the actors act the published policy with the run's widths, not others.
    #[test]
    fn a_flat_policy_of_two_widths_is_built_and_acted_with_them() {
        use crate::algo::skill::tests::{run_config, tempdir};
        use praxis_policy::frozen::{ActingSpec, from_blob};
        use praxis_proto::weights::{Blob, encode_blob};
        let dir = tempdir::Dir::new("flat-widths");
        let mut config = run_config(Algo::Ppo, std::path::PathBuf::new(), &dir.0);
        (config.ppo.hidden, config.ppo.second_hidden, config.ppo.value_hidden) = (24, 8, 4);
        config.validate().unwrap();
        assert_eq!(config.policy_widths(), [24, 8]);
        let flat = Flat::new(&config, &Device::flex().autodiff()).unwrap();
        let (policy, value) = (&flat.model().policy.mean, &flat.model().value);
        let dims = |l: &burn::nn::Linear| l.weight.val().dims();
        assert_eq!([dims(&policy.l1), dims(&policy.l2), dims(&policy.out)], [[25, 24], [24, 8], [8, 4]]);
        assert_eq!([dims(&value.l1), dims(&value.l2), dims(&value.out)], [[25, 4], [4, 4], [4, 1]]);
        let sections = flat.sections(0).unwrap();
        let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        let blob = encode_blob(&refs);
        let spec = ActingSpec::of_run(&config, 1);
        assert!(from_blob(&Blob::parse(&blob).unwrap(), &spec).is_ok());
        let one_width = ActingSpec { hidden: [24, 24], ..spec };
        assert!(from_blob(&Blob::parse(&blob).unwrap(), &one_width).is_err(), "a policy of other widths is refused");
    }
}
