//! HiPPO's batch rows and its joint loss (the HiPPO paper's Eq. 9–10): the manager's
//! clipped surrogate over commitments and the skill policy's over steps, with their
//! baselines, as plain tensor functions of a minibatch.

use burn::optim::GradientsParams;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};
use praxis_policy::hippo::skill_mean;
use praxis_proto::config::RunConfig;

use super::HippoModel;
use crate::math;
use crate::nets::{GaussianPolicy, gaussian_log_prob_entropy, tensor2, to_vec};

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
    /// `[T, skill_obs + latent + 1]`: concat(s[..skill_obs], z, t_rem).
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
    /// The observation entries the skill policy reads (`HippoSpec::skill_obs_dim`).
    pub skill_obs: usize,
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
        add(policy / mean_period + value * config.hippo.value_coef);
    }
    if !steps.is_empty() {
        let (m, s) = (steps.len(), &mb.steps);
        let scale = 1.0 / counts.1 as f64;
        let rows = |v: &[f32], w: usize| v[steps.start * w..steps.end * w].to_vec();
        let in_width = widths.skill_obs + widths.latent + 1;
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
        add(policy + value * config.hippo.value_coef);
    }
    let loss = loss.expect("a shard should hold decisions or steps");
    (GradientsParams::from_grads(loss.backward(), model), out)
}

/// The rows `ks` of the decisions and `ts` of the steps, advantages normalised per level.
pub(super) fn minibatch(batch: &HippoBatch, ks: &[usize], ts: &[usize], w: Widths) -> Minibatch {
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
        input: gather(&s.input, w.skill_obs + w.latent + 1, ts),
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
