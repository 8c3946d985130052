//! The clipped-PPO update (Schulman et al. 2017) over one epoch's batch, read top to
//! bottom as in CleanRL's `ppo_continuous_action.py`.

use std::collections::BTreeMap;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::PpoConfig;

use crate::math;
use crate::nets::{PolicyValue, tensor2, to_vec};
use crate::parallel;
use crate::rng::Rng;

/// One epoch's on-policy batch, flat over every env step.
///
/// # Shapes
/// `obs`: `[n, obs_dim]` (normalised), `actions`: `[n, act_dim]`, the rest `[n]`.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    /// V(s) before the update, for explained variance.
    pub values: Vec<f32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.log_probs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.log_probs.is_empty()
    }
}

/// Sums the squares of every gradient of a module's float parameters.
struct GradSquares<'a> {
    grads: &'a GradientsParams,
    sum: f64,
}

impl ModuleVisitor for GradSquares<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(grad) = self.grads.get::<D>(param.id) {
            self.sum += f64::from(grad.square().sum().into_scalar::<f32>());
        }
    }
}

/// Multiplies every gradient of a module's float parameters by `scale`.
struct GradScale<'a> {
    grads: &'a mut GradientsParams,
    scale: f32,
}

impl ModuleVisitor for GradScale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(grad) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, grad.mul_scalar(self.scale));
        }
    }
}

/// Clips the global L2 norm of all gradients of `module` to `max_norm` (as
/// `torch.nn.utils.clip_grad_norm_`; burn's own `Norm` clipping is per tensor).
/// Returns the norm before clipping.
pub fn clip_global_grad_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut squares = GradSquares { grads, sum: 0.0 };
    module.visit(&mut squares);
    let norm = squares.sum.sqrt();
    if norm > max_norm {
        let mut scale = GradScale { grads, scale: (max_norm / (norm + 1e-6)) as f32 };
        module.visit(&mut scale);
    }
    norm
}

/// What the update reports, averaged over minibatches.
#[derive(Debug, Clone, Default)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub grad_norm: f64,
    pub explained_variance: f64,
    pub passes: u32,
    /// The extra loss term's name and its mean value, when the update has one
    /// ([`Options::extra`]: SPiRL's `prior_kl`, DAPG's `bc_loss`).
    pub extra: Option<(&'static str, f64)>,
}

impl UpdateStats {
    /// Namespaced scalars for metrics.csv and TensorBoard.
    pub fn scalars(&self, out: &mut BTreeMap<String, f64>) {
        out.insert("losses/policy_loss".into(), self.policy_loss);
        out.insert("losses/value_loss".into(), self.value_loss);
        out.insert("losses/entropy".into(), self.entropy);
        out.insert("losses/approx_kl".into(), self.approx_kl);
        out.insert("losses/clipfrac".into(), self.clip_fraction);
        out.insert("losses/grad_norm".into(), self.grad_norm);
        out.insert("losses/explained_variance".into(), self.explained_variance);
        out.insert("losses/update_passes".into(), f64::from(self.passes));
    }

    /// The same scalars under `<prefix>/…` (e.g. `high`, `low`) for a multi-level update.
    pub fn scalars_as(&self, prefix: &str, out: &mut BTreeMap<String, f64>) {
        let mut own = BTreeMap::new();
        self.scalars(&mut own);
        for (key, value) in own {
            out.insert(format!("{prefix}/{}", key.trim_start_matches("losses/")), value);
        }
        if let Some((name, value)) = self.extra.filter(|&(_, value)| value != 0.0) {
            out.insert(format!("{prefix}/{name}"), value);
        }
    }

    /// The extra term's mean value (0 without one).
    pub fn extra_value(&self) -> f64 {
        self.extra.map_or(0.0, |(_, value)| value)
    }
}

/// An extra term of the PPO loss beside the clipped surrogate, the value loss and the
/// entropy bonus: an algorithm's own (SPiRL's prior penalty, DAPG's behaviour cloning),
/// set on an update's [`Options`]. It prepares each minibatch, adds its part to each
/// shard's loss, and reports its mean under its name.
pub trait LossTerm: Send + Sync {
    /// The name its mean value is reported under (`prior_kl`, `bc_loss`).
    fn name(&self) -> &'static str;

    /// Before the passes, with the update's random stream (a term with rows of its own
    /// draws their order here).
    fn begin(&mut self, _rng: &mut Rng) {}

    /// Before each minibatch of `rows` rows.
    fn minibatch(&mut self, _rows: usize) {}

    /// Its loss on `shard` and the coefficient it enters with (times the policy terms'
    /// weight), and the value it reports; `None` adds nothing to this shard.
    fn shard(&self, shard: &Shard<'_>) -> Option<(Tensor<1>, f64, f64)>;
}

/// What a [`LossTerm`] sees of one shard of a minibatch, on the shard's own graph.
pub struct Shard<'s> {
    /// The shard's observations `[m, obs]`, as the policy reads them.
    pub obs: Tensor<2>,
    /// The policy's Gaussian on them, (mean `[m, act]`, log σ `[act]`), where it is one.
    pub gaussian: Option<(Tensor<2>, Tensor<1>)>,
    /// The policy's log-probabilities of actions `[n, act]` in states `[n, obs]`: the
    /// shard's model on rows of the term's own.
    pub log_prob: &'s dyn Fn(Tensor<2>, Tensor<2>) -> Tensor<1>,
    /// Whether this is the minibatch's first shard (a term over rows of its own goes there).
    pub first: bool,
    /// 1 / the minibatch's rows: a sum over the shard's rows times this adds up to the
    /// minibatch's mean.
    pub scale: f64,
}

/// How one PPO update runs, beyond its hyperparameters.
pub struct Options<'a> {
    /// Minibatches per pass.
    pub minibatches: u32,
    /// Weight of the policy terms: 0 trains the value alone (a critic warm-up).
    pub policy_coef: f64,
    /// An algorithm's extra loss term, or none.
    pub extra: Option<&'a mut dyn LossTerm>,
    /// Threads of the data-parallel minibatch (see [`parallel::shard_rows`]); 1 runs each minibatch
    /// on the calling thread.
    pub threads: usize,
}

impl Options<'_> {
    /// The update `config` describes, on `threads` threads.
    pub fn of(config: &PpoConfig, threads: usize) -> Self {
        Self { minibatches: config.minibatches, policy_coef: 1.0, extra: None, threads }
    }
}

/// One minibatch's rows, gathered from the epoch's batch; advantages normalised over the
/// whole minibatch (CleanRL's `norm_adv`) before it is sharded.
struct Minibatch {
    rows: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
}

/// What a shard's loss terms contribute to the minibatch's: each is a sum over the
/// shard's rows divided by the minibatch's row count, so the shards add up to the means.
struct ShardOut {
    new_log_probs: Vec<f32>,
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    extra: f64,
}

/// The loss of rows `range` of `mb` and its gradients, on `model`'s own graph, with the
/// extra term's part.
#[allow(clippy::too_many_arguments)]
fn shard_loss<M: PolicyValue>(
    model: &M,
    mb: &Minibatch,
    range: std::ops::Range<usize>,
    batch: &Batch,
    config: &PpoConfig,
    extra: Option<&dyn LossTerm>,
    policy_coef: f64,
    device: &Device,
) -> (GradientsParams, ShardOut) {
    let (m, first_shard) = (range.len(), range.start == 0);
    let scale = 1.0 / mb.rows as f64;
    let (od, ad) = (batch.obs_dim, batch.act_dim);
    let obs = tensor2(mb.obs[range.start * od..range.end * od].to_vec(), m, od, device);
    let actions = tensor2(mb.actions[range.start * ad..range.end * ad].to_vec(), m, ad, device);
    let old_log_probs = Tensor::<1>::from_floats(&mb.old_log_probs[range.clone()], device);
    let advantages = Tensor::<1>::from_floats(&mb.advantages[range.clone()], device);
    let returns = Tensor::<1>::from_floats(&mb.returns[range], device);

    let terms = model.policy_terms(obs.clone(), actions);
    let (log_probs, entropy) = (terms.log_prob, terms.entropy);
    let ratio = (log_probs.clone() - old_log_probs).exp();
    let surrogate = ratio.clone() * advantages.clone();
    let clipped = ratio.clamp(1.0 - config.clip, 1.0 + config.clip) * advantages;
    let policy_loss = surrogate.min_pair(clipped).sum().neg() * scale;
    let value_loss = (model.state_value(obs.clone()) - returns).square().sum() * (0.5 * scale);
    let entropy_sum = entropy.sum() * scale;
    let mut loss = (policy_loss.clone() - entropy_sum.clone() * config.entropy_coef) * policy_coef + value_loss.clone() * config.value_coef;
    let mut extra_value = 0.0;
    if let Some(term) = extra {
        let log_prob = |obs: Tensor<2>, actions: Tensor<2>| model.policy_terms(obs, actions).log_prob;
        let shard = Shard { obs, gaussian: terms.gaussian, log_prob: &log_prob, first: first_shard, scale };
        if let Some((term_loss, coef, value)) = term.shard(&shard) {
            extra_value = value;
            loss = loss + term_loss * (coef * policy_coef);
        }
    }
    let out = ShardOut {
        new_log_probs: to_vec(log_probs.detach()),
        policy_loss: f64::from(policy_loss.into_scalar::<f32>()),
        value_loss: f64::from(value_loss.into_scalar::<f32>()),
        entropy: f64::from(entropy_sum.into_scalar::<f32>()),
        extra: extra_value,
    };
    (GradientsParams::from_grads(loss.backward(), model), out)
}

/// Runs `update_epochs` passes of shuffled minibatches of clipped PPO over `batch`.
/// Advantages are normalised per minibatch (CleanRL's `norm_adv`).
pub fn update<M: PolicyValue>(
    model: M,
    optimizer: &mut ModuleOptimizer,
    batch: &Batch,
    config: &PpoConfig,
    rng: &mut Rng,
    device: &Device,
) -> (M, UpdateStats) {
    update_with(model, optimizer, batch, config, Options::of(config, 1), rng, device)
}

/// [`update`] with explicit [`Options`]: minibatch count, prior penalty, policy weight and
/// data-parallel threads.
///
/// Data parallelism ([`parallel::gradients`]): each minibatch is split into shards; every shard computes
/// its part of the loss (sums over its rows divided by the minibatch's size) and its
/// gradients on its own thread, on a copy of the model with fresh autodiff leaves; the
/// gradients are summed in shard order — the minibatch's gradient, whatever the timing —
/// then clipped and applied in one optimizer step. The random stream (one shuffle per
/// pass) is the same for every thread count; only float summation order differs.
pub fn update_with<M: PolicyValue>(
    mut model: M,
    optimizer: &mut ModuleOptimizer,
    batch: &Batch,
    config: &PpoConfig,
    options: Options<'_>,
    rng: &mut Rng,
    device: &Device,
) -> (M, UpdateStats) {
    let n = batch.len();
    if n == 0 {
        return (model, UpdateStats::default());
    }
    let minibatch = n.div_ceil(options.minibatches.max(1) as usize).max(1);
    let mut order: Vec<usize> = (0..n).collect();
    let mut stats = UpdateStats { explained_variance: math::explained_variance(&batch.values, &batch.returns), ..Default::default() };
    let mut count = 0.0;
    let mut extra = options.extra;
    if let Some(term) = extra.as_deref_mut() {
        term.begin(rng);
    }
    let mut extra_sum = 0.0;
    'passes: for _ in 0..config.update_epochs {
        stats.passes += 1;
        rng.shuffle(&mut order);
        let mut pass_kl = 0.0;
        let mut pass_minibatches = 0.0;
        for chunk in order.chunks(minibatch) {
            let gather = |source: &[f32], width: usize| praxis_policy::math::gather_rows(source, width, chunk);
            let mut advantages = gather(&batch.advantages, 1);
            math::normalise(&mut advantages);
            let mb = Minibatch {
                rows: chunk.len(),
                obs: gather(&batch.obs, batch.obs_dim),
                actions: gather(&batch.actions, batch.act_dim),
                old_log_probs: gather(&batch.log_probs, 1),
                advantages,
                returns: gather(&batch.returns, 1),
            };
            if let Some(term) = extra.as_deref_mut() {
                term.minibatch(mb.rows);
            }
            let term = extra.as_deref();
            let (mut grads, outs) = parallel::gradients(&model, mb.rows, options.threads, |model, range| {
                shard_loss(model, &mb, range, batch, config, term, options.policy_coef, device)
            });
            let new_log_probs: Vec<f32> = outs.iter().flat_map(|out| out.new_log_probs.iter().copied()).collect();
            let kl = math::approx_kl(&new_log_probs, &mb.old_log_probs);
            stats.approx_kl += kl;
            stats.clip_fraction += math::clip_fraction(&new_log_probs, &mb.old_log_probs, config.clip);
            for out in &outs {
                stats.policy_loss += out.policy_loss;
                stats.value_loss += out.value_loss;
                stats.entropy += out.entropy;
                extra_sum += out.extra;
            }
            pass_kl += kl;
            pass_minibatches += 1.0;
            count += 1.0;

            stats.grad_norm += clip_global_grad_norm(&model, &mut grads, config.max_grad_norm);
            model = optimizer.step(config.learning_rate, model, grads);
        }
        if config.target_kl > 0.0 && pass_kl / pass_minibatches > config.target_kl {
            break 'passes;
        }
    }
    if count > 0.0 {
        for value in [
            &mut stats.policy_loss,
            &mut stats.value_loss,
            &mut stats.entropy,
            &mut stats.approx_kl,
            &mut stats.clip_fraction,
            &mut stats.grad_norm,
            &mut extra_sum,
        ] {
            *value /= count;
        }
    }
    stats.extra = extra.map(|term| (term.name(), extra_sum));
    (model, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::ActorCritic;
    use burn::optim::AdamConfig;

    fn grads_of(model: &ActorCritic, device: &Device) -> GradientsParams {
        let obs = tensor2(vec![1.0, -2.0, 0.5, 3.0], 2, 2, device);
        let loss = model.value(obs).square().sum() * 100.0;
        GradientsParams::from_grads(loss.backward(), model)
    }

    #[test]
    fn global_norm_clipping_matches_the_plain_norm() {
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 1);
        let model = ActorCritic::new(2, 1, 8, &device);
        let mut grads = grads_of(&model, &device);
        let norm = clip_global_grad_norm(&model, &mut grads, 0.5);
        assert!(norm > 0.5, "the test loss should have a large gradient, got {norm}");
        // Every tensor scaled by one factor: the clipped global norm is 0.5.
        let clipped = clip_global_grad_norm(&model, &mut grads, f64::INFINITY);
        assert!((clipped - 0.5).abs() < 1e-3, "{clipped}");
    }

    #[test]
    fn the_update_raises_the_probability_of_advantaged_actions() {
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 2);
        let model = ActorCritic::new(2, 1, 16, &device);
        let mut optimizer = AdamConfig::new().init();
        // Action +1 is good, −1 bad, in the same state.
        let batch = Batch {
            obs_dim: 2,
            act_dim: 1,
            obs: vec![0.5, 0.5, 0.5, 0.5],
            actions: vec![1.0, -1.0],
            log_probs: vec![-1.4189, -1.4189],
            advantages: vec![1.0, -1.0],
            returns: vec![1.0, 0.0],
            values: vec![0.0, 0.0],
        };
        let config = PpoConfig { minibatches: 1, update_epochs: 20, learning_rate: 1e-2, ..PpoConfig::default() };
        let mean_before = to_vec(model.policy.mean.forward(tensor2(vec![0.5, 0.5], 1, 2, &device)))[0];
        let (model, stats) = update(model, &mut optimizer, &batch, &config, &mut Rng::new(0), &device);
        let mean_after = to_vec(model.policy.mean.forward(tensor2(vec![0.5, 0.5], 1, 2, &device)))[0];
        assert!(mean_after > mean_before + 0.05, "mean {mean_before} → {mean_after}");
        assert!(stats.approx_kl > 0.0 && stats.passes == 20);
    }
}
