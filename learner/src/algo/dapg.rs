//! DAPG, demo-augmented policy gradient (Rajeswaran et al., 2018), in its PPO form: flat
//! PPO from the task's behaviour-cloned policy, its loss augmented in every minibatch by
//! a behaviour-cloning term on the demonstrations the clone was made of,
//!
//!   L_k = L_PPO + λ_k · mean over demonstrations of −log π(a | s),  λ_k = λ0 · λ1^k,
//!
//! k the epochs already trained, so the demonstrations guide the first epochs and the
//! task's reward the later ones. The paper weights its demonstration term by the batch's
//! largest advantage as well; with advantages normalised per minibatch that factor is a
//! constant of order one, left to λ0. Observations keep the dataset's statistics, as for
//! every run that starts from a clone.
//!
//! Settings: `[dapg]` (`bc_weight` = λ0, `bc_decay` = λ1) and `[ppo]`. Checkpoint records:
//! the flat learner's, and `dapg.json` (the epochs trained, which set λ_k).

use std::path::Path;

use burn::tensor::Device;
use praxis_proto::config::{Algo, RunConfig};
use praxis_proto::frame::Segment;

use super::flat::Flat;
use super::{Algorithm, EpochUpdate, Record, read_json};
use crate::error::{AlgoError, SkillsError};
use crate::nets::NetError;
use crate::ppo::{LossTerm, Shard};
use crate::rng::Rng;
use crate::trajectory::EpisodeTracker;

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::Dapg];

/// The learner of a `dapg` run.
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn Algorithm>, AlgoError> {
    Ok(Box::new(Dapg::new(config, device)?))
}

/// λ_k = λ0 · λ1^k: the behaviour-cloning term's weight in epoch `k` (0-based).
pub fn bc_weight(lambda0: f64, lambda1: f64, k: u32) -> f64 {
    lambda0 * lambda1.powf(f64::from(k))
}

/// DAPG's behaviour-cloning term: each minibatch's loss gains `coef · mean −log π(a | s)`
/// over as many demonstration rows as the minibatch has, taken in turn from an order
/// shuffled once per update.
struct BcTerm<'a> {
    /// `[n, obs]`, normalised as the policy reads them.
    obs: &'a [f32],
    /// `[n, act]`.
    actions: &'a [f32],
    obs_dim: usize,
    act_dim: usize,
    coef: f64,
    order: Vec<usize>,
    cursor: usize,
    /// The minibatch's demonstration rows: (obs, actions).
    rows: Option<(Vec<f32>, Vec<f32>)>,
}

impl<'a> BcTerm<'a> {
    fn new(obs: &'a [f32], actions: &'a [f32], (obs_dim, act_dim): (usize, usize), coef: f64) -> Self {
        Self { obs, actions, obs_dim, act_dim, coef, order: Vec::new(), cursor: 0, rows: None }
    }
}

impl LossTerm for BcTerm<'_> {
    fn name(&self) -> &'static str {
        "bc_loss"
    }

    fn begin(&mut self, rng: &mut Rng) {
        self.order = (0..self.obs.len() / self.obs_dim).collect();
        rng.shuffle(&mut self.order);
    }

    fn minibatch(&mut self, rows: usize) {
        if self.order.is_empty() {
            return;
        }
        let picked: Vec<usize> = (0..rows).map(|i| self.order[(self.cursor + i) % self.order.len()]).collect();
        self.cursor = (self.cursor + rows) % self.order.len();
        let gather = praxis_policy::math::gather_rows;
        self.rows = Some((gather(self.obs, self.obs_dim, &picked), gather(self.actions, self.act_dim, &picked)));
    }

    fn shard(&self, shard: &Shard<'_>) -> Option<(burn::tensor::Tensor<1>, f64, f64)> {
        let (obs, actions) = self.rows.as_ref().filter(|_| shard.first)?;
        let (od, ad) = (self.obs_dim, self.act_dim);
        let n = obs.len() / od;
        let device = shard.obs.device();
        let log_prob =
            (shard.log_prob)(crate::nets::tensor2(obs.clone(), n, od, &device), crate::nets::tensor2(actions.clone(), n, ad, &device));
        let nll = log_prob.mean().neg();
        let value = f64::from(nll.clone().detach().into_scalar::<f32>());
        Some((nll, self.coef, value))
    }
}

/// What a checkpoint keeps of DAPG beyond the flat learner's records.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct DapgRecord {
    epochs_trained: u32,
}

pub struct Dapg {
    flat: Flat,
    lambda0: f64,
    lambda1: f64,
    /// The demonstrations, normalised with the frozen statistics: `[n, obs]`, `[n, act]`.
    demo_obs: Vec<f32>,
    demo_actions: Vec<f32>,
    /// The task's (obs, act) widths, the demonstrations' rows.
    dims: (usize, usize),
    epochs_trained: u32,
}

impl Dapg {
    /// The task's behaviour-cloned policy and its demonstrations, both from the skills file.
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, AlgoError> {
        let file = praxis_proto::skills::SkillsFile::read(&config.skills).map_err(SkillsError::File)?;
        let flat = Flat::with_skills(config, device, Some(&file))?;
        let (mut demo_obs, demo_actions) = crate::skills::load_demos(&file, config.task)?;
        let task = config.task_info();
        if demo_obs.len() % task.obs_dim != 0 || demo_actions.len() / task.act_dim != demo_obs.len() / task.obs_dim {
            return Err(SkillsError::File(format!("{}: demonstrations of another task's shape", config.skills.display())).into());
        }
        flat.normaliser().apply(&mut demo_obs);
        let (lambda0, lambda1) = (config.dapg.bc_weight, config.dapg.bc_decay);
        Ok(Self { flat, lambda0, lambda1, demo_obs, demo_actions, dims: (task.obs_dim, task.act_dim), epochs_trained: 0 })
    }
}

impl Algorithm for Dapg {
    fn aux_dim(&self) -> usize {
        self.flat.aux_dim()
    }

    fn sections(&self, total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        self.flat.sections(total_env_steps)
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let weight = bc_weight(self.lambda0, self.lambda1, self.epochs_trained);
        let mut bc = (weight > 0.0).then(|| BcTerm::new(&self.demo_obs, &self.demo_actions, self.dims, weight));
        let mut update = self.flat.update_with(segments, tracker, rng, bc.as_mut().map(|b| b as &mut dyn LossTerm));
        update.scalars.insert("dapg/bc_weight".into(), weight);
        self.epochs_trained += 1;
        update
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let mut records = self.flat.records()?;
        let state = DapgRecord { epochs_trained: self.epochs_trained };
        records.push(("dapg.json".into(), serde_json::to_vec_pretty(&state).expect("the dapg state should serialise")));
        Ok(records)
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        self.flat.restore(dir)?;
        let state: DapgRecord = read_json(dir, "dapg.json")?;
        self.epochs_trained = state.epochs_trained;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::skill::tests::{run_config, skills_file, tempdir};
    use crate::nets::{ActorCritic, tensor2, to_vec};
    use crate::ppo::{Batch, Options, update_with};
    use burn::optim::AdamConfig;
    use praxis_proto::config::PpoConfig;
    use praxis_proto::frame::{SUCCESS, TERMINATED};

    #[test]
    fn the_bc_weight_decays_geometrically_from_lambda0() {
        let by_hand = [0.1, 0.1 * 0.95, 0.1 * 0.95 * 0.95, 0.1 * 0.95 * 0.95 * 0.95];
        for (k, want) in by_hand.iter().enumerate() {
            assert!((bc_weight(0.1, 0.95, k as u32) - want).abs() < 1e-15, "epoch {k}");
        }
        assert_eq!(bc_weight(0.5, 0.0, 0), 0.5, "λ1 = 0: the first epoch only");
        assert_eq!(bc_weight(0.5, 0.0, 1), 0.0);
        assert_eq!(bc_weight(0.5, 1.0, 1000), 0.5, "λ1 = 1: a constant term");
    }

    /// The epoch's loss gains λ_k times the demonstrations' mean −log π, λ_k decaying per
    /// epoch, and a restored learner continues the decay where the checkpoint left it.
    #[test]
    fn each_epoch_adds_the_decayed_bc_term_and_a_restore_keeps_the_epoch_count() {
        let dir = tempdir::Dir::new("dapg");
        let skills = skills_file(&dir.0);
        let mut config = run_config(Algo::Dapg, skills, &dir.0);
        (config.dapg.bc_weight, config.dapg.bc_decay) = (0.4, 0.5);
        config.validate().unwrap();
        let device = Device::flex().autodiff();
        let mut dapg = Dapg::new(&config, &device).unwrap();
        // The demonstrations are the file's, normalised as the policy reads them.
        let file = praxis_proto::skills::SkillsFile::read(&config.skills).unwrap();
        let (mut raw, actions) = crate::skills::load_demos(&file, config.task).unwrap();
        dapg.flat.normaliser().apply(&mut raw);
        assert_eq!((dapg.demo_obs.clone(), dapg.demo_actions.clone()), (raw, actions));
        let segment = Segment {
            policy_version: 1,
            actor_id: 0,
            env_id: 0,
            episode_id: 1,
            segment_index: 0,
            flags: TERMINATED | SUCCESS,
            obs: vec![0.1; 8 * 25],
            actions: vec![0.1; 8 * 4],
            log_probs: vec![-3.0; 8],
            rewards: (0..8).map(|t| if t == 7 { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![0.1; 25],
        };
        let mut tracker = EpisodeTracker::default();
        let mut weights = Vec::new();
        for _ in 0..2 {
            let update = dapg.update(vec![segment.clone()], &mut tracker, &mut Rng::new(1));
            weights.push(update.scalars["dapg/bc_weight"]);
            assert!(update.scalars["losses/bc_loss"].is_finite());
        }
        assert_eq!(weights, [0.4, 0.2]);
        let checkpoint = dir.0.join("checkpoint");
        std::fs::create_dir_all(&checkpoint).unwrap();
        for (name, bytes) in dapg.records().unwrap() {
            std::fs::write(checkpoint.join(name), bytes).unwrap();
        }
        let mut restored = Dapg::new(&config, &device).unwrap();
        restored.restore(&checkpoint).unwrap();
        let update = restored.update(vec![segment], &mut tracker, &mut Rng::new(1));
        assert_eq!(update.scalars["dapg/bc_weight"], 0.1, "the third epoch's weight after a restore");
    }

    /// The BC term's loss is the plain mean −log N(a; μ(s), σ) over the demonstrations,
    /// and its gradient pulls the policy towards them where the surrogate is silent.
    #[test]
    fn the_bc_term_is_the_mean_negative_log_likelihood_of_the_demonstrations_and_pulls_towards_them() {
        let device = burn::tensor::Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 4);
        let model = ActorCritic::new(2, 1, 16, &device);
        // No advantage anywhere: only the BC term moves the policy.
        let batch = Batch {
            obs_dim: 2,
            act_dim: 1,
            obs: vec![0.5, -0.5, 0.5, -0.5],
            actions: vec![0.0, 0.0],
            log_probs: vec![-0.9189, -0.9189],
            advantages: vec![0.0, 0.0],
            returns: vec![0.0, 0.0],
            values: vec![0.0, 0.0],
        };
        let (demo_obs, demo_actions) = (vec![0.5, -0.5, 1.0, 2.0], vec![0.8, 0.8]);
        // The plain reference, on the model before its first step.
        let means = to_vec(model.policy.mean.forward(tensor2(demo_obs.clone(), 2, 2, &device)));
        let log_std = to_vec(model.policy.log_std.val());
        let reference: f64 =
            (0..2).map(|i| -praxis_policy::math::gaussian_log_prob(&demo_actions[i..i + 1], &means[i..i + 1], &log_std)).sum::<f64>() / 2.0;
        let config = PpoConfig { minibatches: 1, update_epochs: 1, learning_rate: 1e-2, ..PpoConfig::default() };
        let mut bc = BcTerm::new(&demo_obs, &demo_actions, (2, 1), 1.0);
        let options = Options { extra: Some(&mut bc), ..Options::of(&config, 1) };
        let mut optimizer = AdamConfig::new().init();
        let (model, stats) = update_with(model, &mut optimizer, &batch, &config, options, &mut Rng::new(0), &device);
        assert!((stats.extra_value() - reference).abs() < 1e-5, "{} against {reference}", stats.extra_value());
        let config = PpoConfig { update_epochs: 30, ..config };
        let mut bc = BcTerm::new(&demo_obs, &demo_actions, (2, 1), 1.0);
        let options = Options { extra: Some(&mut bc), ..Options::of(&config, 1) };
        let (model, later) = update_with(model, &mut optimizer, &batch, &config, options, &mut Rng::new(0), &device);
        let after = to_vec(model.policy.mean.forward(tensor2(demo_obs, 2, 2, &device)));
        assert!(
            later.extra_value() < stats.extra_value(),
            "the demonstrations grow likelier: {} → {}",
            stats.extra_value(),
            later.extra_value()
        );
        assert!(after.iter().zip(&means).all(|(a, m)| (a - 0.8).abs() < (m - 0.8).abs()), "{means:?} → {after:?}");
    }
}
