//! HiPPO, hierarchical PPO with random time-commitment (ALGORITHMS.md §4, the HiPPO paper),
//! on the synchronous runtime: the manager and the skills act frozen for an epoch and are
//! updated together after it, on one joint objective.
//!
//! One rollout segment is one commitment: the actor draws a period p, the manager picks z
//! for the segment's first state, and the skill policy acts for p steps (fewer when the
//! episode or the epoch ends first). Per step the actor records [`HippoAux`]: z, log π_h
//! and p; the time remaining of step i is (p − i) / p_max.
//!
//! The update, per epoch (all data of one weight version):
//! - **manager**: the semi-MDP of decisions, R_k = Σ_{i<d_k} γ^i r and discount γ^{d_k} to
//!   the next decision ([`math::commitment_returns`]), GAE over decisions with the state
//!   baseline V_h(s) read at the decision states ([`math::gae_discounted`]);
//! - **skills**: GAE over the episode's steps with the latent-dependent baseline
//!   V_l(s, z, t_rem) on [`math::baseline_features`]; z is treated as observed (the paper's
//!   Lemma 1); where a piece is cut (time limit, epoch end) the value after it is V_h of
//!   the next state, since the next latent is not drawn yet and V_h is V_l's mean over it;
//! - **one loss**: L_manager / mean period + L_skill, both clipped at ε (`hippo.clip`), no
//!   entropy term, plus the value losses (`ppo.value_coef`) — [`math::HippoTerms`] is its
//!   plain reference; `hippo.update_epochs` passes of `hippo.minibatches` minibatches, each
//!   pairing a slice of the decisions with a slice of the steps, one Adam step per level
//!   on its global-norm-clipped gradient (`ppo.max_grad_norm`, each level's own, at
//!   `hippo.learning_rate` and `hippo.skill_learning_rate`). The steps' rows are data-parallel
//!   over the update's threads ([`parallel::gradients`]); the first shard carries the
//!   manager's rows.
//!
//! Modes: `hippo.latents` = n > 0 trains a categorical manager and the skills from scratch,
//! with running observation statistics as flat PPO; 0 adapts a skills file — the manager
//! starts as its prior, the skill policy's mean as its decoder (each given a zero-weighted
//! column for its time input, so both start as extracted), under the skills' frozen
//! observation statistics.
//!
//! Checkpoint records: `model.bpk`, `manager_optimizer.bpk`, `skill_optimizer.bpk` and `hippo.json` (the normaliser and
//! the epochs done).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, TaskInfo};
use praxis_proto::frame::{HippoAux, Segment};
use praxis_proto::skills::SkillsFile;
use serde::{Deserialize, Serialize};

use super::{Algorithm, EpochUpdate, NormaliserRecord, Record, optimizer_bytes, read_json, read_record};
use crate::math;
use crate::nets::{self, GaussianPolicy, Mlp, NetError, gaussian_log_prob_entropy, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::parallel;
use crate::ppo::clip_global_grad_norm;
use crate::rng::Rng;
use crate::trajectory::{self, EpisodeTracker, SegmentGroup};

pub use praxis_policy::hippo::{HippoActor, HippoSpec, manager_input, skill_input, skill_mean, time_remaining};

/// One level of the hierarchy: its policy and its baseline.
#[derive(Module, Debug)]
pub struct Level {
    pub policy: GaussianPolicy,
    pub value: Mlp,
}

/// Every network HiPPO trains.
#[derive(Module, Debug)]
pub struct HippoModel {
    /// π_h(z | s, p / p_max) — its mean network gives the logits of discrete latents, or the
    /// mean of continuous ones (whose log σ is the other field) — and V_h(s), the manager's
    /// state baseline.
    pub manager: Level,
    /// π_l(a | s, z, t_rem) = N(tanh(f(s, z, t_rem)), σ²) and V_l(s, z, t_rem) on
    /// [`math::baseline_features`].
    pub skill: Level,
}

/// HiPPO's own checkpoint state (`hippo.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct HippoState {
    epochs_done: u32,
    #[serde(flatten)]
    normaliser: NormaliserRecord,
}

/// The manager's rows of an epoch: one per commitment.
#[derive(Debug, Clone, Default)]
pub struct Decisions {
    /// `[K, obs + 1]`: concat(s, p / p_max), normalised.
    pub input: Vec<f32>,
    /// `[K, obs]`: s, for V_h.
    pub obs: Vec<f32>,
    /// `[K, latent]`.
    pub z: Vec<f32>,
    pub old_log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub values: Vec<f32>,
    /// The drawn period p of each commitment and the steps it ran.
    pub periods: Vec<u32>,
    pub durations: Vec<usize>,
}

/// The skill policy's rows of an epoch: one per env step.
#[derive(Debug, Clone, Default)]
pub struct Steps {
    /// `[T, obs + latent + 1]`: concat(s, z, t_rem).
    pub input: Vec<f32>,
    /// `[T, baseline width]`.
    pub features: Vec<f32>,
    /// `[T, act]`.
    pub actions: Vec<f32>,
    pub old_log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub values: Vec<f32>,
}

/// An epoch's batch: both levels.
#[derive(Debug, Clone, Default)]
pub struct HippoBatch {
    pub decisions: Decisions,
    pub steps: Steps,
}

/// The shapes the joint loss needs.
#[derive(Debug, Clone, Copy)]
pub struct Widths {
    pub obs: usize,
    pub act: usize,
    pub latent: usize,
    pub features: usize,
    pub discrete: bool,
}

/// What one minibatch's loss reports (sums over its rows divided by the minibatch's counts,
/// so shards add up).
#[derive(Debug, Clone, Default)]
pub struct LossOut {
    pub manager_new: Vec<f32>,
    pub skill_new: Vec<f32>,
    pub manager_policy_loss: f64,
    pub skill_policy_loss: f64,
    pub manager_value_loss: f64,
    pub skill_value_loss: f64,
    pub manager_entropy: f64,
    pub skill_entropy: f64,
}

/// A minibatch: rows of decisions and of steps, advantages normalised per level.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    pub decisions: Decisions,
    pub steps: Steps,
}

/// log π_h(z | x) and its entropy per row: categorical (z one-hot) or Gaussian.
///
/// # Shapes
/// `input`: `[m, obs + 1]`, `z`: `[m, latent]` → (`[m]`, `[m]`)
pub fn manager_log_prob_entropy(manager: &GaussianPolicy, input: Tensor<2>, z: Tensor<2>, discrete: bool) -> (Tensor<1>, Tensor<1>) {
    let out = manager.mean.forward(input);
    if discrete {
        let log_p = log_softmax(out, 1);
        let chosen = (log_p.clone() * z).sum_dim(1).squeeze_dim::<1>(1);
        let entropy = (log_p.clone().exp() * log_p).sum_dim(1).squeeze_dim::<1>(1).neg();
        (chosen, entropy)
    } else {
        gaussian_log_prob_entropy(out, manager.log_std.val(), z)
    }
}

/// The clipped surrogate's sum over rows, `Σ min(ρ A, clip(ρ) A)`.
fn surrogate_sum(log_probs: Tensor<1>, old: Tensor<1>, advantages: Tensor<1>, clip: f64) -> Tensor<1> {
    let ratio = (log_probs - old).exp();
    let clipped = ratio.clone().clamp(1.0 - clip, 1.0 + clip) * advantages.clone();
    (ratio * advantages).min_pair(clipped).sum()
}

/// The joint loss of a shard of a minibatch and its gradients: the manager's rows
/// `decisions` (all of the minibatch's, or none) and the steps' rows `steps`; each sum is
/// divided by the minibatch's own counts `(decision_rows, step_rows)`.
#[allow(clippy::too_many_arguments)]
pub fn joint_loss(
    model: &HippoModel,
    mb: &Minibatch,
    decisions: std::ops::Range<usize>,
    steps: std::ops::Range<usize>,
    counts: (usize, usize),
    widths: Widths,
    config: &RunConfig,
    mean_period: f64,
    device: &Device,
) -> (GradientsParams, LossOut) {
    let h = &config.hippo;
    let mut out = LossOut::default();
    let mut loss: Option<Tensor<1>> = None;
    let mut add = |term: Tensor<1>| {
        loss = Some(match loss.take() {
            Some(l) => l + term,
            None => term,
        })
    };
    let scalar = |t: &Tensor<1>| f64::from(t.clone().detach().into_scalar::<f32>());
    if !decisions.is_empty() {
        let (m, d) = (decisions.len(), &mb.decisions);
        let scale = 1.0 / counts.0 as f64;
        let rows = |v: &[f32], w: usize| v[decisions.start * w..decisions.end * w].to_vec();
        let input = tensor2(rows(&d.input, widths.obs + 1), m, widths.obs + 1, device);
        let z = tensor2(rows(&d.z, widths.latent), m, widths.latent, device);
        let (log_probs, entropy) = manager_log_prob_entropy(&model.manager.policy, input, z, widths.discrete);
        let old = Tensor::<1>::from_floats(&d.old_log_probs[decisions.clone()], device);
        let advantages = Tensor::<1>::from_floats(&d.advantages[decisions.clone()], device);
        let policy = surrogate_sum(log_probs.clone(), old, advantages, h.clip).neg() * scale;
        let obs = tensor2(rows(&d.obs, widths.obs), m, widths.obs, device);
        let returns = Tensor::<1>::from_floats(&d.returns[decisions.clone()], device);
        let value = (model.manager.value.forward(obs).squeeze_dim::<1>(1) - returns).square().sum() * (0.5 * scale);
        out.manager_new = to_vec(log_probs.detach());
        out.manager_policy_loss = scalar(&policy);
        out.manager_value_loss = scalar(&value);
        out.manager_entropy = scalar(&(entropy.sum() * scale));
        add(policy / mean_period + value * config.ppo.value_coef);
    }
    if !steps.is_empty() {
        let (m, s) = (steps.len(), &mb.steps);
        let scale = 1.0 / counts.1 as f64;
        let rows = |v: &[f32], w: usize| v[steps.start * w..steps.end * w].to_vec();
        let in_width = widths.obs + widths.latent + 1;
        let input = tensor2(rows(&s.input, in_width), m, in_width, device);
        let actions = tensor2(rows(&s.actions, widths.act), m, widths.act, device);
        let (log_probs, entropy) =
            gaussian_log_prob_entropy(skill_mean(&model.skill.policy, input), model.skill.policy.log_std.val(), actions);
        let old = Tensor::<1>::from_floats(&s.old_log_probs[steps.clone()], device);
        let advantages = Tensor::<1>::from_floats(&s.advantages[steps.clone()], device);
        let policy = surrogate_sum(log_probs.clone(), old, advantages, h.clip).neg() * scale;
        let features = tensor2(rows(&s.features, widths.features), m, widths.features, device);
        let returns = Tensor::<1>::from_floats(&s.returns[steps.clone()], device);
        let value = (model.skill.value.forward(features).squeeze_dim::<1>(1) - returns).square().sum() * (0.5 * scale);
        out.skill_new = to_vec(log_probs.detach());
        out.skill_policy_loss = scalar(&policy);
        out.skill_value_loss = scalar(&value);
        out.skill_entropy = scalar(&(entropy.sum() * scale));
        add(policy + value * config.ppo.value_coef);
    }
    let loss = loss.expect("a shard should hold decisions or steps");
    (GradientsParams::from_grads(loss.backward(), model), out)
}

/// Adam of either level (CleanRL's ε = 1e-5).
fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-5).init()
}

/// Moves the gradients of `module`'s parameters out of `grads` into their own set.
fn split_off<M: Module>(grads: &mut GradientsParams, module: &M) -> GradientsParams {
    struct Split<'a> {
        from: &'a mut GradientsParams,
        to: GradientsParams,
    }
    impl burn::module::ModuleVisitor for Split<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(grad) = self.from.remove::<D>(param.id) {
                self.to.register(param.id, grad);
            }
        }
    }
    let mut split = Split { from: grads, to: GradientsParams::new() };
    module.visit(&mut split);
    split.to
}

/// The first layer of `mlp` given `extra` more inputs with zero weights: the same function
/// of the old inputs, which the new ones do not change until trained.
pub fn widen_input(mut mlp: Mlp, extra: usize) -> Mlp {
    let weight = mlp.l1.weight.val().detach();
    let (device, [_, hidden]) = (weight.device(), weight.dims());
    let zeros = Tensor::<2>::zeros([extra, hidden], &device);
    // A parameter must be a leaf: the joined values, not the join's graph node.
    let joined = Tensor::cat(vec![weight, zeros], 0).into_data();
    mlp.l1.weight = Param::from_tensor(Tensor::from_data(joined, &device));
    mlp
}

pub struct Hippo {
    config: RunConfig,
    task: TaskInfo,
    spec: HippoSpec,
    aux: HippoAux,
    widths: Widths,
    /// Present between updates (an update consumes and returns it).
    model: Option<HippoModel>,
    /// Adam of each level (their learning rates may differ).
    manager_optimizer: ModuleOptimizer,
    skill_optimizer: ModuleOptimizer,
    normaliser: ObsNormaliser,
    /// From scratch the observation statistics follow the data; adapted skills keep the
    /// statistics they were extracted under.
    learn_normaliser: bool,
    epochs_done: u32,
    device: Device,
}

impl Hippo {
    /// The networks of the run's mode (see the module's documentation).
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, String> {
        let task = config.task_info();
        let h = &config.hippo;
        let (od, ad) = (task.obs_dim, task.act_dim);
        let base = HippoSpec {
            latents: h.latents as usize,
            latent: h.latents as usize,
            manager_hidden: h.manager_hidden as usize,
            skill_hidden: h.skill_hidden as usize,
            random_period: h.random_period,
            min_period: h.min_period,
            max_period: h.max_period,
            period: h.period,
        };
        let skill_log_std = |skill: &mut GaussianPolicy| {
            skill.log_std = Param::from_tensor(Tensor::<1>::ones([ad], device) * h.skill_init_log_std);
        };
        let (spec, manager, skill, normaliser, learn_normaliser) = if h.latents > 0 {
            let (manager, mut skill) = HippoActor::networks(&base, od, ad, device);
            skill_log_std(&mut skill);
            (base, manager, skill, ObsNormaliser::new(od), true)
        } else {
            let file = SkillsFile::read(&config.skills)?;
            let m = &file.meta;
            if m.obs_dim != od || m.act_dim != ad {
                return Err(format!("skills: made for obs {} act {}, task {} has obs {od} act {ad}", m.obs_dim, m.act_dim, task.name));
            }
            m.serves(config.algo)?;
            let mut skills = crate::skills::load(&file, device)?;
            let (prior, decoder) = (skills.priors.remove(0), skills.decoders.remove(0));
            let spec = HippoSpec { latents: 0, latent: m.latent_dim, manager_hidden: m.hidden, skill_hidden: m.hidden, ..base };
            let manager = GaussianPolicy { mean: widen_input(prior.mean, 1), log_std: prior.log_std };
            let mut skill = GaussianPolicy { mean: widen_input(decoder, 1), log_std: Param::from_tensor(Tensor::<1>::zeros([ad], device)) };
            skill_log_std(&mut skill);
            (spec, manager, skill, skills.normaliser, false)
        };
        let discrete = spec.latents > 0;
        let features = math::baseline_width(od, spec.latent, discrete);
        let hidden = h.baseline_hidden as usize;
        let model = HippoModel {
            manager: Level { policy: manager, value: Mlp::new(od, hidden, 1, 1.0, device) },
            skill: Level { policy: skill, value: Mlp::new(features, hidden, 1, 1.0, device) },
        };
        // Every weight drawn now, in one order (the data-parallel update copies the model).
        nets::materialize(&model);
        Ok(Self {
            config: config.clone(),
            task,
            aux: HippoAux { latent: spec.latent },
            widths: Widths { obs: od, act: ad, latent: spec.latent, features, discrete },
            spec,
            model: Some(model),
            manager_optimizer: adam(),
            skill_optimizer: adam(),
            normaliser,
            learn_normaliser,
            epochs_done: 0,
            device: device.clone(),
        })
    }

    fn model(&self) -> &HippoModel {
        self.model.as_ref().expect("the model should be present between updates")
    }

    fn inner(&self) -> Device {
        self.device.clone().inner()
    }

    fn normalised(&self, raw: &[f32]) -> Vec<f32> {
        let mut obs = raw.to_vec();
        self.normaliser.apply(&mut obs);
        obs
    }

    /// `net`'s single output per row of `x` `[n, width]`, without a graph.
    fn values(&self, net: &Mlp, x: &[f32], width: usize) -> Vec<f32> {
        let n = x.len() / width;
        if n == 0 {
            return Vec::new();
        }
        to_vec(net.valid().forward(tensor2(x.to_vec(), n, width, &self.inner())))
    }

    /// The epoch's batch of both levels, from its segment groups (see the module's
    /// documentation), and the raw observations (for the statistics).
    pub fn build(&self, groups: &[SegmentGroup]) -> (HippoBatch, Vec<f32>) {
        let (od, l, aux) = (self.widths.obs, self.widths.latent, self.aux);
        let longest = self.spec.longest_period();
        let (gamma, lambda) = (self.config.hippo.gamma, self.config.ppo.gae_lambda as f32);
        let mut batch = HippoBatch::default();
        let mut raw_obs = Vec::new();
        let mut boot_raw = Vec::new();
        let mut step_z = Vec::new();
        let mut t_rem = Vec::new();
        // Each decision's state is its segment's first step.
        let mut first_steps = Vec::new();
        for group in groups {
            for segment in &group.segments {
                let row = &segment.aux[..aux.dim()];
                let period = aux.period(row) as u32;
                first_steps.push(raw_obs.len() / od);
                batch.decisions.z.extend_from_slice(aux.z(row));
                batch.decisions.old_log_probs.push(aux.log_prob_high(row));
                batch.decisions.periods.push(period);
                batch.decisions.durations.push(segment.steps());
                raw_obs.extend_from_slice(&segment.obs);
                for i in 0..segment.steps() {
                    step_z.extend_from_slice(aux.z(row));
                    t_rem.push(time_remaining(period, i, longest));
                }
                batch.steps.actions.extend_from_slice(&segment.actions);
                batch.steps.old_log_probs.extend_from_slice(&segment.log_probs);
            }
            if let Some(obs) = group.bootstrap_obs() {
                boot_raw.extend_from_slice(obs);
            }
        }
        let step_obs = self.normalised(&raw_obs);
        let decision_obs: Vec<f32> = first_steps.iter().flat_map(|&t| step_obs[t * od..(t + 1) * od].iter().copied()).collect();
        let boot_obs = self.normalised(&boot_raw);
        batch.decisions.input = manager_input(&decision_obs, &batch.decisions.periods, od, longest);
        batch.steps.input = skill_input(&step_obs, &step_z, &t_rem, od, l);
        batch.steps.features = math::baseline_features(&step_obs, &step_z, &t_rem, od, l, self.widths.discrete);
        let model = self.model();
        let decision_values = self.values(&model.manager.value, &decision_obs, od);
        let boot_values = self.values(&model.manager.value, &boot_obs, od);
        let step_values = self.values(&model.skill.value, &batch.steps.features, self.widths.features);

        let (mut k_at, mut t_at, mut b_at) = (0usize, 0usize, 0usize);
        for group in groups {
            let count = group.segments.len();
            let steps = group.steps();
            let bootstrap = if group.bootstrap_obs().is_some() {
                b_at += 1;
                boot_values[b_at - 1]
            } else {
                0.0
            };
            let rewards: Vec<f32> = group.segments.iter().flat_map(|s| s.rewards.iter().copied()).collect();
            let durations = &batch.decisions.durations[k_at..k_at + count];
            let (returns, discounts) = math::commitment_returns(&rewards, durations, gamma);
            let values = &decision_values[k_at..k_at + count];
            let (adv, ret) = math::gae_discounted(&returns, &discounts, values, bootstrap, lambda);
            batch.decisions.advantages.extend(adv);
            batch.decisions.returns.extend(ret);
            batch.decisions.values.extend_from_slice(values);
            let values = &step_values[t_at..t_at + steps];
            let (adv, ret) = math::gae(&rewards, values, bootstrap, gamma as f32, lambda);
            batch.steps.advantages.extend(adv);
            batch.steps.returns.extend(ret);
            batch.steps.values.extend_from_slice(values);
            (k_at, t_at) = (k_at + count, t_at + steps);
        }
        batch.decisions.obs = decision_obs;
        (batch, raw_obs)
    }

    /// Table 2 of the paper under the frozen policy that acted: the mean over steps of
    /// max_{z' ≠ z} π_l(a_t | s_t, z') / π_l(a_t | s_t, z). Discrete latents try every other
    /// one; continuous ones the latents of up to 6 decisions spread over the epoch.
    pub fn other_latent_prob_max(&self, batch: &HippoBatch) -> f64 {
        let (od, l, ad) = (self.widths.obs, self.widths.latent, self.widths.act);
        let width = od + l + 1;
        let s = &batch.steps;
        let n = s.old_log_probs.len();
        if n == 0 {
            return 0.0;
        }
        let inner = self.inner();
        let skill = self.model().skill.policy.valid();
        let log_std = to_vec(skill.log_std.val());
        let log_probs = |input: &[f32]| -> Vec<f64> {
            let means = to_vec(skill_mean(&skill, tensor2(input.to_vec(), n, width, &inner)));
            (0..n).map(|r| math::gaussian_log_prob(&s.actions[r * ad..(r + 1) * ad], &means[r * ad..(r + 1) * ad], &log_std)).collect()
        };
        let taken = log_probs(&s.input);
        let alternatives: Vec<Vec<f32>> = if self.widths.discrete {
            (0..l).map(|j| (0..l).map(|i| if i == j { 1.0 } else { 0.0 }).collect()).collect()
        } else {
            let k = batch.decisions.periods.len();
            let picks = k.min(6);
            (0..picks).map(|i| batch.decisions.z[(i * k / picks) * l..(i * k / picks + 1) * l].to_vec()).collect()
        };
        let mut best = vec![0.0f64; n];
        for alternative in &alternatives {
            let mut input = s.input.clone();
            for r in 0..n {
                input[r * width + od..r * width + od + l].copy_from_slice(alternative);
            }
            let other = log_probs(&input);
            for r in 0..n {
                let own = &s.input[r * width + od..r * width + od + l];
                if own != alternative.as_slice() {
                    best[r] = best[r].max((other[r] - taken[r]).exp());
                }
            }
        }
        best.iter().sum::<f64>() / n as f64
    }

    /// The joint update over an epoch's batch; returns the scalars it measured.
    pub fn train(&mut self, batch: &HippoBatch, rng: &mut Rng) -> BTreeMap<String, f64> {
        let h = self.config.hippo.clone();
        let (k, t) = (batch.decisions.periods.len(), batch.steps.old_log_probs.len());
        let mut scalars = BTreeMap::new();
        let mean_period =
            if k == 0 { h.mean_period() } else { batch.decisions.periods.iter().map(|&p| f64::from(p)).sum::<f64>() / k as f64 };
        let mut model = self.model.take().expect("the model should be present before the update");
        let (mut k_order, mut t_order): (Vec<usize>, Vec<usize>) = ((0..k).collect(), (0..t).collect());
        let minibatches = h.minibatches.max(1) as usize;
        let (k_chunk, t_chunk) = (k.div_ceil(minibatches).max(1), t.div_ceil(minibatches).max(1));
        let widths = self.widths;
        let threads = self.config.update_threads();
        let mut sums = [0.0f64; 12];
        let skill_lr = h.skill_learning_rate();
        let mut count = 0.0;
        for _ in 0..h.update_epochs {
            rng.shuffle(&mut k_order);
            rng.shuffle(&mut t_order);
            for m in 0..minibatches {
                let ks = &k_order[(m * k_chunk).min(k)..((m + 1) * k_chunk).min(k)];
                let ts = &t_order[(m * t_chunk).min(t)..((m + 1) * t_chunk).min(t)];
                if ks.is_empty() && ts.is_empty() {
                    continue;
                }
                let mb = minibatch(batch, ks, ts, widths);
                let (mut grads, outs) = parallel::gradients(&model, ts.len().max(1), threads, |model, range| {
                    // The first shard also carries every decision of the minibatch.
                    let decisions = if range.start == 0 { 0..ks.len() } else { 0..0 };
                    let steps = if ts.is_empty() { 0..0 } else { range };
                    joint_loss(
                        model,
                        &mb,
                        decisions,
                        steps,
                        (ks.len().max(1), ts.len().max(1)),
                        widths,
                        &self.config,
                        mean_period,
                        &self.device,
                    )
                });
                let manager_new: Vec<f32> = outs.iter().flat_map(|o| o.manager_new.iter().copied()).collect();
                let skill_new: Vec<f32> = outs.iter().flat_map(|o| o.skill_new.iter().copied()).collect();
                let add = |f: fn(&LossOut) -> f64| outs.iter().map(f).sum::<f64>();
                let terms = [
                    add(|o| o.manager_policy_loss),
                    add(|o| o.skill_policy_loss),
                    add(|o| o.manager_value_loss),
                    add(|o| o.skill_value_loss),
                    add(|o| o.manager_entropy),
                    add(|o| o.skill_entropy),
                    if ks.is_empty() { 0.0 } else { math::approx_kl(&manager_new, &mb.decisions.old_log_probs) },
                    if ts.is_empty() { 0.0 } else { math::approx_kl(&skill_new, &mb.steps.old_log_probs) },
                    if ks.is_empty() { 0.0 } else { math::clip_fraction(&manager_new, &mb.decisions.old_log_probs, h.clip) },
                    if ts.is_empty() { 0.0 } else { math::clip_fraction(&skill_new, &mb.steps.old_log_probs, h.clip) },
                    // Each level's gradient clipped on its own: the skills' (far larger, from
                    // a narrow Gaussian over every step) would otherwise shrink the manager's.
                    clip_global_grad_norm(&model.manager, &mut grads, self.config.ppo.max_grad_norm),
                    clip_global_grad_norm(&model.skill, &mut grads, self.config.ppo.max_grad_norm),
                ];
                for (sum, term) in sums.iter_mut().zip(terms) {
                    *sum += term;
                }
                count += 1.0;
                let manager_grads = split_off(&mut grads, &model.manager);
                let HippoModel { manager, skill } = model;
                model = HippoModel {
                    manager: self.manager_optimizer.step(h.learning_rate, manager, manager_grads),
                    skill: self.skill_optimizer.step(skill_lr, skill, grads),
                };
            }
        }
        self.model = Some(model);
        let names = [
            "manager/policy_loss",
            "skill/policy_loss",
            "manager/value_loss",
            "skill/value_loss",
            "manager/entropy",
            "skill/entropy",
            "manager/approx_kl",
            "skill/approx_kl",
            "manager/clipfrac",
            "skill/clipfrac",
            "manager/grad_norm",
            "skill/grad_norm",
        ];
        for (name, sum) in names.iter().zip(sums) {
            scalars.insert((*name).to_string(), if count > 0.0 { sum / count } else { 0.0 });
        }
        scalars.insert("manager/explained_variance".into(), math::explained_variance(&batch.decisions.values, &batch.decisions.returns));
        scalars.insert("skill/explained_variance".into(), math::explained_variance(&batch.steps.values, &batch.steps.returns));
        scalars.insert("hippo/mean_period_weight".into(), mean_period);
        scalars
    }
}

/// The rows `ks` of the decisions and `ts` of the steps, advantages normalised per level.
fn minibatch(batch: &HippoBatch, ks: &[usize], ts: &[usize], w: Widths) -> Minibatch {
    let gather = praxis_policy::math::gather_rows;
    let (d, s) = (&batch.decisions, &batch.steps);
    let mut decisions = Decisions {
        input: gather(&d.input, w.obs + 1, ks),
        obs: gather(&d.obs, w.obs, ks),
        z: gather(&d.z, w.latent, ks),
        old_log_probs: gather(&d.old_log_probs, 1, ks),
        advantages: gather(&d.advantages, 1, ks),
        returns: gather(&d.returns, 1, ks),
        ..Default::default()
    };
    let mut steps = Steps {
        input: gather(&s.input, w.obs + w.latent + 1, ts),
        features: gather(&s.features, w.features, ts),
        actions: gather(&s.actions, w.act, ts),
        old_log_probs: gather(&s.old_log_probs, 1, ts),
        advantages: gather(&s.advantages, 1, ts),
        returns: gather(&s.returns, 1, ts),
        ..Default::default()
    };
    math::normalise(&mut decisions.advantages);
    math::normalise(&mut steps.advantages);
    Minibatch { decisions, steps }
}

impl Algorithm for Hippo {
    fn aux_dim(&self) -> usize {
        self.aux.dim()
    }

    fn sections(&self, _total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        let model = self.model();
        Ok(vec![
            ("hippo".into(), serde_json::to_vec(&self.spec).expect("the hippo spec should serialise")),
            ("manager".into(), nets::to_bytes(&model.manager.policy)?),
            ("skill".into(), nets::to_bytes(&model.skill.policy)?),
            ("obs_norm".into(), self.normaliser.to_bytes()),
        ])
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let started = std::time::Instant::now();
        let (groups, ends) = trajectory::group(segments);
        let episodes = tracker.add_groups(&groups, &ends);
        let (batch, raw_obs) = self.build(&groups);
        let other = self.other_latent_prob_max(&batch);
        let build_s = started.elapsed().as_secs_f64();
        let mut scalars = self.train(&batch, rng);
        scalars.insert("time/build_s".into(), build_s);
        scalars.insert("hippo/other_latent_prob_max".into(), other);
        let d = &batch.decisions;
        let k = d.periods.len().max(1) as f64;
        scalars.insert("hippo/period_mean".into(), d.periods.iter().map(|&p| f64::from(p)).sum::<f64>() / k);
        scalars.insert("hippo/duration_mean".into(), d.durations.iter().sum::<usize>() as f64 / k);
        let h = &self.config.hippo;
        let (low, high) = if h.random_period { (h.min_period, h.max_period) } else { (h.period, h.period) };
        for p in low..=high {
            let share = d.periods.iter().filter(|&&q| q == p).count() as f64 / k;
            scalars.insert(format!("hippo/period_hist_{p:02}"), share);
        }
        if self.widths.discrete {
            // The share of decisions per latent: a collapsed manager shows here.
            let l = self.widths.latent;
            for j in 0..l {
                let share = d.z.chunks_exact(l).filter(|z| z[j] > 0.5).count() as f64 / k;
                scalars.insert(format!("hippo/latent_frac_{j}"), share);
            }
        }
        scalars.insert("samples/decisions".into(), d.periods.len() as f64);
        scalars.insert("samples/steps".into(), batch.steps.old_log_probs.len() as f64);
        let log_std = to_vec(self.model().skill.policy.log_std.val());
        scalars.insert("skill/log_std_mean".into(), log_std.iter().map(|&v| f64::from(v)).sum::<f64>() / log_std.len() as f64);
        if self.learn_normaliser {
            self.normaliser.update(&raw_obs);
        }
        self.epochs_done += 1;
        EpochUpdate { scalars, episodes, histograms: BTreeMap::new() }
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let state = HippoState { epochs_done: self.epochs_done, normaliser: NormaliserRecord::of(&self.normaliser) };
        Ok(vec![
            ("model.bpk".into(), nets::to_bytes(self.model())?),
            ("manager_optimizer.bpk".into(), optimizer_bytes(&self.manager_optimizer)?),
            ("skill_optimizer.bpk".into(), optimizer_bytes(&self.skill_optimizer)?),
            ("hippo.json".into(), serde_json::to_vec_pretty(&state).expect("the hippo state should serialise")),
        ])
    }

    /// Networks, optimizer and state; nothing changes unless every record reads.
    fn restore(&mut self, dir: &Path) -> Result<(), String> {
        let state: HippoState = read_json(dir, "hippo.json")?;
        let normaliser = state.normaliser.restore(dir, "hippo.json", self.task.obs_dim)?;
        let model = nets::load_bytes(self.model().clone(), &read_record(dir, "model")?).map_err(|e| format!("model.bpk: {e}"))?;
        let optimizer = |name: &str| crate::checkpoint::read_optimizer(dir, name, adam()).map_err(|e| e.to_string());
        let (manager_optimizer, skill_optimizer) = (optimizer("manager_optimizer")?, optimizer("skill_optimizer")?);
        self.model = Some(model);
        (self.manager_optimizer, self.skill_optimizer) = (manager_optimizer, skill_optimizer);
        self.normaliser = normaliser;
        self.epochs_done = state.epochs_done;
        Ok(())
    }
}

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::Hippo];

/// The learner of a run of one of [`ALGOS`].
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn super::Algorithm>, String> {
    Ok(Box::new(Hippo::new(config, device)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::skill::tests::{skills_file, tempdir};
    use praxis_proto::config::{Algo, HippoConfig, Task, Variant};
    use praxis_proto::frame::{EPOCH_CUT, SUCCESS, TERMINATED};
    use praxis_proto::weights::{Blob, encode_blob};

    fn config(latents: u32, skills: std::path::PathBuf) -> RunConfig {
        let hippo = HippoConfig { manager_hidden: 8, skill_hidden: 16, baseline_hidden: 8, ..HippoConfig::for_latents(latents) };
        let config = RunConfig {
            run_id: "hippo-test".into(),
            task: Task::SlipperyPush,
            variant: Variant::Downstream,
            algo: Algo::Hippo,
            actors: 1,
            envs_per_actor: 1,
            epochs: 1,
            steps_per_epoch: 64,
            seed: 1,
            segment_steps: hippo.longest_period(),
            run_dir: "unused".into(),
            skills,
            hippo,
            env: Default::default(),
            tensorboard_images: 0,
            max_actors: 0,
            instance: String::new(),
            learner_threads: 1,
            actor_patience_s: 0.0,
            keep_checkpoints: 0,
            ..RunConfig::default()
        };
        config.validate().unwrap();
        config
    }

    fn learner(latents: u32) -> (Hippo, tempdir::Dir) {
        let dir = tempdir::Dir::new(&format!("hippo{latents}"));
        let skills = if latents == 0 { skills_file(&dir.0) } else { std::path::PathBuf::new() };
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 5);
        (Hippo::new(&config(latents, skills), &device).unwrap(), dir)
    }

    /// The actor's policy of the learner's next version.
    fn actor_of(learner: &Hippo) -> HippoActor {
        let sections = learner.sections(0).unwrap();
        let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        let blob = encode_blob(&refs);
        HippoActor::from_blob(&Blob::parse(&blob).unwrap(), 25, 4).unwrap()
    }

    /// One commitment of `steps` steps of period `period` with latent `z`, rewarded at `reward_at`.
    fn segment(index: u32, steps: usize, period: u32, z: &[f32], flags: u16, reward_at: Option<usize>) -> Segment {
        let aux = HippoAux { latent: z.len() };
        let mut s = Segment {
            policy_version: 1,
            actor_id: 0,
            env_id: 0,
            episode_id: 3,
            segment_index: index,
            flags,
            obs: (0..steps * 25).map(|i| ((i * 7 + index as usize) % 11) as f32 * 0.1 - 0.5).collect(),
            actions: (0..steps * 4).map(|i| (i % 3) as f32 * 0.2 - 0.2).collect(),
            log_probs: vec![-3.0; steps],
            rewards: (0..steps).map(|t| if Some(t) == reward_at { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![0.3; 25],
        };
        for _ in 0..steps {
            aux.write(&mut s.aux, z, -1.5, period);
        }
        s
    }

    fn one_hot(j: usize) -> Vec<f32> {
        (0..6).map(|i| if i == j { 1.0 } else { 0.0 }).collect()
    }

    #[test]
    fn the_actor_and_the_learner_give_a_decision_and_an_action_one_log_probability() {
        for latents in [6, 0] {
            let (learner, _dir) = learner(latents);
            let actor = actor_of(&learner);
            let obs: Vec<f32> = (0..3 * 25).map(|i| (i % 13) as f32 * 0.1 - 0.6).collect();
            let periods = [5, 9, 15];
            let mut rng = Rng::new(9);
            let decisions = actor.decide(&obs, &periods, &mut rng);
            let inner = learner.inner();
            let model = learner.model().valid();
            let l = learner.widths.latent;
            let input = manager_input(&obs, &periods, 25, 15);
            let (log_probs, _) = manager_log_prob_entropy(
                &model.manager.policy,
                tensor2(input, 3, 26, &inner),
                tensor2(decisions.z.clone(), 3, l, &inner),
                latents > 0,
            );
            for (a, b) in to_vec(log_probs).iter().zip(&decisions.log_probs) {
                assert!((a - b).abs() < 1e-4, "{latents}: manager {a} vs actor {b}");
            }
            let t_rem = [1.0, 0.4, 1.0 / 15.0];
            let (actions, action_log_probs) = actor.step(&obs, &decisions.z, &t_rem, &mut rng);
            let x = skill_input(&obs, &decisions.z, &t_rem, 25, l);
            let mean = skill_mean(&model.skill.policy, tensor2(x, 3, 25 + l + 1, &inner));
            let (log_probs, _) = gaussian_log_prob_entropy(mean, model.skill.policy.log_std.val(), tensor2(actions, 3, 4, &inner));
            for (a, b) in to_vec(log_probs).iter().zip(&action_log_probs) {
                assert!((a - b).abs() < 1e-3, "{latents}: skill {a} vs actor {b}");
            }
        }
    }

    #[test]
    fn adapted_skills_start_as_extracted_whatever_the_time_inputs() {
        let (learner, dir) = learner(0);
        let file = SkillsFile::read(&dir.0.join("skills.bin")).unwrap();
        let inner = learner.inner();
        let skills = crate::skills::load(&file, &inner).unwrap();
        let model = learner.model().valid();
        let obs: Vec<f32> = (0..2 * 25).map(|i| (i % 7) as f32 * 0.2 - 0.5).collect();
        let l = file.meta.latent_dim;
        let z: Vec<f32> = (0..2 * l).map(|i| i as f32 * 0.3 - 0.4).collect();
        let decoded = to_vec(crate::skills::decode(skills.decoder(), tensor2(concat(&obs, &z, l), 2, 25 + l, &inner)));
        let prior = to_vec(skills.prior().mean.forward(tensor2(obs.clone(), 2, 25, &inner)));
        for t in [1.0f32, 0.2] {
            let x = skill_input(&obs, &z, &[t, t], 25, l);
            assert_eq!(to_vec(skill_mean(&model.skill.policy, tensor2(x, 2, 25 + l + 1, &inner))), decoded, "t_rem {t}");
            let input = manager_input(&obs, &[15, 3], 25, 15);
            assert_eq!(to_vec(model.manager.policy.mean.forward(tensor2(input, 2, 26, &inner))), prior);
        }
        assert_eq!(to_vec(model.manager.policy.log_std.val()), to_vec(skills.prior().log_std.val()));
        assert_eq!(to_vec(model.skill.policy.log_std.val()), vec![-3.0; 4]);
    }

    fn concat(obs: &[f32], z: &[f32], l: usize) -> Vec<f32> {
        praxis_policy::hier::concat_rows(&[(obs, 25), (z, l)], obs.len() / 25)
    }

    #[test]
    fn the_batch_holds_one_decision_per_commitment_with_semi_mdp_advantages() {
        let (learner, _dir) = learner(6);
        // An episode of commitments 7/7 + 4/9 + 3/15, the last cut by the epoch; then one
        // that succeeds at its 5th step.
        let groups = vec![
            SegmentGroup {
                segments: vec![
                    segment(0, 7, 7, &one_hot(2), 0, Some(6)),
                    segment(1, 4, 9, &one_hot(0), 0, None),
                    segment(2, 3, 15, &one_hot(5), EPOCH_CUT, Some(1)),
                ],
            },
            SegmentGroup { segments: vec![Segment { episode_id: 4, ..segment(0, 5, 12, &one_hot(1), TERMINATED | SUCCESS, Some(4)) }] },
        ];
        let (batch, raw) = learner.build(&groups);
        let d = &batch.decisions;
        assert_eq!((d.periods.clone(), d.durations.clone()), (vec![7, 9, 15, 12], vec![7, 4, 3, 5]));
        assert_eq!(batch.steps.old_log_probs.len(), 19);
        assert_eq!(raw.len(), 19 * 25);
        // Time remaining at every step: (p − i) / 15.
        let width = 25 + 6 + 1;
        let t_rem: Vec<f32> = batch.steps.input.chunks_exact(width).map(|row| row[width - 1]).collect();
        let expected: Vec<f32> =
            [(7, 7), (9, 4), (15, 3), (12, 5)].iter().flat_map(|&(p, n)| (0..n).map(move |i| time_remaining(p, i, 15))).collect();
        assert_eq!(t_rem, expected);
        assert_eq!(t_rem[0], 7.0 / 15.0);
        // The manager's advantages by the plain semi-MDP reference.
        let inner = learner.inner();
        let v_h = |obs: &[f32]| to_vec(learner.model().manager.value.valid().forward(tensor2(obs.to_vec(), obs.len() / 25, 25, &inner)));
        let gamma = learner.config.hippo.gamma;
        let rewards: Vec<f32> = groups[0].segments.iter().flat_map(|s| s.rewards.clone()).collect();
        let (returns, discounts) = math::commitment_returns(&rewards, &[7, 4, 3], gamma);
        let values = v_h(&d.obs[..3 * 25]);
        let boot = v_h(&learner.normalised(&[0.3; 25]))[0];
        let reference = math::gae_discounted_reference(&returns, &discounts, &values, boot, learner.config.ppo.gae_lambda);
        for (got, want) in d.advantages[..3].iter().zip(&reference) {
            assert!((f64::from(*got) - want).abs() < 1e-5, "{:?} vs {reference:?}", &d.advantages[..3]);
        }
        let last_values = v_h(&d.obs[3 * 25..]);
        let terminal = math::gae_discounted_reference(&[gamma.powi(4) as f32], &[gamma.powi(5) as f32], &last_values, 0.0, 0.95);
        assert!((f64::from(d.advantages[3]) - terminal[0]).abs() < 1e-5, "a termination bootstraps with 0");
        // The steps' advantages: GAE with V_l, the cut bootstrapped with V_h of the next state.
        let s = &batch.steps;
        let (adv, _) = math::gae(&rewards, &s.values[..14], boot, gamma as f32, 0.95);
        assert_eq!(&s.advantages[..14], adv.as_slice());
        let features = math::baseline_features(&learner.normalised(&raw[..25]), &one_hot(2), &[time_remaining(7, 0, 15)], 25, 6, true);
        assert_eq!(&s.features[..features.len()], features.as_slice());
    }

    #[test]
    fn the_joint_loss_is_the_plain_objective_and_its_gradient_trains_both_levels() {
        let (learner, _dir) = learner(6);
        let groups = vec![SegmentGroup {
            segments: vec![segment(0, 6, 6, &one_hot(1), 0, Some(5)), segment(1, 4, 8, &one_hot(3), TERMINATED | SUCCESS, Some(3))],
        }];
        let (batch, _) = learner.build(&groups);
        let mb = minibatch(&batch, &[0, 1], &(0..10).collect::<Vec<_>>(), learner.widths);
        let model = learner.model().clone();
        let (grads, out) = joint_loss(&model, &mb, 0..2, 0..10, (2, 10), learner.widths, &learner.config, 7.0, &learner.device);
        let terms = math::HippoTerms {
            manager_new: &out.manager_new,
            manager_old: &mb.decisions.old_log_probs,
            manager_advantages: &mb.decisions.advantages,
            skill_new: &out.skill_new,
            skill_old: &mb.steps.old_log_probs,
            skill_advantages: &mb.steps.advantages,
            mean_period: 7.0,
            clip: learner.config.hippo.clip,
        };
        let tensor = out.manager_policy_loss / 7.0 + out.skill_policy_loss;
        assert!((tensor - terms.policy_loss()).abs() < 1e-5, "{tensor} vs {}", terms.policy_loss());
        let manager_reference = math::clipped_surrogate_loss(&out.manager_new, &mb.decisions.old_log_probs, &mb.decisions.advantages, 0.1);
        assert!((out.manager_policy_loss - manager_reference).abs() < 1e-5);
        // Every network gets a gradient: both policies and both baselines.
        for (name, id) in [
            ("manager", model.manager.policy.mean.l1.weight.id),
            ("manager_value", model.manager.value.l1.weight.id),
            ("skill", model.skill.policy.mean.l1.weight.id),
            ("skill_value", model.skill.value.l1.weight.id),
        ] {
            let grad = grads.get::<2>(id).unwrap_or_else(|| panic!("{name} has no gradient"));
            assert!(f64::from(grad.abs().sum().into_scalar::<f32>()) > 0.0, "{name}");
        }
        // Split over two shards (the manager's rows in the first), the gradient is the same.
        let (sharded, _) = parallel::gradients(&model, 10, 2, |model, range| {
            let decisions = if range.start == 0 { 0..2 } else { 0..0 };
            joint_loss(model, &mb, decisions, range, (2, 10), learner.widths, &learner.config, 7.0, &learner.device)
        });
        let (a, b) = (
            grads.get::<2>(model.skill.policy.mean.l1.weight.id).unwrap(),
            sharded.get::<2>(model.skill.policy.mean.l1.weight.id).unwrap(),
        );
        assert!(f64::from((a - b).abs().max().into_scalar::<f32>()) < 1e-6);
    }

    #[test]
    fn an_update_raises_the_probability_of_advantaged_commitments_and_round_trips_a_checkpoint() {
        let (mut learner, dir) = learner(6);
        let actor = actor_of(&learner);
        // Latent 4 is rewarded at once, every other latent never: the manager learns to pick 4.
        let obs = vec![0.1f32; 25];
        let mut rng = Rng::new(3);
        let mut segments = Vec::new();
        for episode in 0..24u64 {
            let decision = actor.decide(&obs, &[5], &mut rng);
            let j = decision.z.iter().position(|&v| v > 0.5).unwrap();
            let good = j == 4 || episode % 6 == 0;
            let z = one_hot(if episode % 6 == 0 { 4 } else { j });
            let mut s = segment(0, 5, 5, &z, if good { TERMINATED | SUCCESS } else { TRUNCATED_FLAG }, good.then_some(4));
            s.obs = obs.repeat(5);
            s.episode_id = episode;
            s.env_id = 0;
            let lp = {
                let inner = learner.inner();
                let model = learner.model().valid();
                let (lp, _) = manager_log_prob_entropy(
                    &model.manager.policy,
                    tensor2(manager_input(&obs, &[5], 25, 15), 1, 26, &inner),
                    tensor2(z.clone(), 1, 6, &inner),
                    true,
                );
                to_vec(lp)[0]
            };
            let aux = HippoAux { latent: 6 };
            s.aux.clear();
            for _ in 0..5 {
                aux.write(&mut s.aux, &z, lp, 5);
            }
            segments.push(s);
        }
        let prob_of_4 = |learner: &Hippo| {
            let inner = learner.inner();
            let model = learner.model().valid();
            let (lp, _) = manager_log_prob_entropy(
                &model.manager.policy,
                tensor2(manager_input(&obs, &[5], 25, 15), 1, 26, &inner),
                tensor2(one_hot(4), 1, 6, &inner),
                true,
            );
            f64::from(to_vec(lp)[0]).exp()
        };
        let before = prob_of_4(&learner);
        let mut tracker = EpisodeTracker::default();
        let update = learner.update(segments, &mut tracker, &mut Rng::new(1));
        let after = prob_of_4(&learner);
        // The clip (ε = 0.1) bounds one epoch's step: about +10 % of the probability.
        assert!(after > before * 1.08, "π_h(4) {before} → {after}");
        for key in [
            "manager/approx_kl",
            "skill/approx_kl",
            "manager/policy_loss",
            "skill/policy_loss",
            "hippo/period_mean",
            "hippo/other_latent_prob_max",
            "hippo/period_hist_05",
        ] {
            assert!(update.scalars.get(key).is_some_and(|v| v.is_finite()), "{key}: {:?}", update.scalars.get(key));
        }
        assert_eq!(update.scalars["hippo/period_mean"], 5.0);
        assert_eq!(update.scalars["hippo/period_hist_05"], 1.0);
        assert_eq!(update.scalars["hippo/period_hist_15"], 0.0);
        assert!(update.scalars["manager/approx_kl"] > 0.0);
        // A checkpoint restores what it saved, bit for bit.
        let records = learner.records().unwrap();
        let ckpt = dir.0.join("ckpt");
        std::fs::create_dir_all(&ckpt).unwrap();
        for (name, bytes) in &records {
            std::fs::write(ckpt.join(name), bytes).unwrap();
        }
        let (mut fresh, _dir2) = self::learner(6);
        assert_ne!(fresh.sections(0).unwrap(), learner.sections(0).unwrap());
        fresh.restore(&ckpt).unwrap();
        assert_eq!(fresh.sections(0).unwrap(), learner.sections(0).unwrap());
        assert_eq!(fresh.epochs_done, 1);
        std::fs::write(ckpt.join("hippo.json"), b"{").unwrap();
        assert!(fresh.restore(&ckpt).unwrap_err().contains("hippo.json"));
    }

    const TRUNCATED_FLAG: u16 = praxis_proto::frame::TRUNCATED;
}
