//! The clipped-PPO update (Schulman et al. 2017) over one epoch's batch, read top to
//! bottom as in CleanRL's `ppo_continuous_action.py`.

use std::collections::BTreeMap;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::PpoConfig;

use crate::math;
use crate::nets::{GaussianPolicy, PolicyValue, gaussian_kl_tensor, tensor2, to_vec};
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
    /// Mean KL(π ‖ prior) when the update is regularised towards a prior (SPiRL).
    pub prior_kl: f64,
    /// Mean −log π(a | s) of the demonstration minibatches, with a [`BcTerm`].
    pub bc_loss: f64,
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
        if self.prior_kl != 0.0 {
            out.insert(format!("{prefix}/prior_kl"), self.prior_kl);
        }
    }
}

/// A KL penalty towards a fixed prior policy (SPiRL's regularisation): the loss gains
/// `coef · mean KL(π(·|s) ‖ prior(·|s))`.
pub struct PriorPenalty<'a> {
    pub prior: &'a GaussianPolicy,
    pub coef: f64,
}

/// A behaviour-cloning term on demonstrations (DAPG's): each minibatch's loss gains
/// `coef · mean −log π(a | s)` over as many demonstration rows as the minibatch has,
/// taken in turn from an order shuffled once per update.
pub struct BcTerm<'a> {
    /// `[n, obs]`, normalised as the policy reads them.
    pub obs: &'a [f32],
    /// `[n, act]`.
    pub actions: &'a [f32],
    pub coef: f64,
}

/// How one PPO update runs, beyond its hyperparameters.
pub struct Options<'a> {
    /// Minibatches per pass.
    pub minibatches: u32,
    /// A KL penalty towards a prior (SPiRL), or none.
    pub prior: Option<PriorPenalty<'a>>,
    /// Weight of the policy terms: 0 trains the value alone (a critic warm-up).
    pub policy_coef: f64,
    /// A behaviour-cloning term on demonstrations, or none.
    pub bc: Option<BcTerm<'a>>,
    /// Threads of the data-parallel minibatch (see [`parallel::shard_rows`]); 1 runs each minibatch
    /// on the calling thread.
    pub threads: usize,
}

impl Options<'_> {
    /// The update `config` describes, on `threads` threads.
    pub fn of(config: &PpoConfig, threads: usize) -> Self {
        Self { minibatches: config.minibatches, prior: None, policy_coef: 1.0, bc: None, threads }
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
    /// The demonstration rows of a [`BcTerm`] (obs, actions) and its coefficient.
    demos: Option<(Vec<f32>, Vec<f32>, f64)>,
}

/// What a shard's loss terms contribute to the minibatch's: each is a sum over the
/// shard's rows divided by the minibatch's row count, so the shards add up to the means.
struct ShardOut {
    new_log_probs: Vec<f32>,
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    prior_kl: f64,
    bc_loss: f64,
}

/// The loss of rows `range` of `mb` and its gradients, on `model`'s own graph. The
/// demonstration term, a mean over its own rows, goes with the first shard.
#[allow(clippy::too_many_arguments)]
fn shard_loss<M: PolicyValue>(
    model: &M,
    mb: &Minibatch,
    range: std::ops::Range<usize>,
    batch: &Batch,
    config: &PpoConfig,
    prior: Option<&PriorPenalty<'_>>,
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
    let mut prior_kl = 0.0;
    if let Some(penalty) = prior {
        let (mean, log_std) = terms.gaussian.expect("a prior penalty needs a Gaussian policy");
        let prior_mean = penalty.prior.mean.forward(obs).detach();
        let kl = gaussian_kl_tensor(mean, log_std, prior_mean, penalty.prior.log_std.val().detach()).sum() * scale;
        prior_kl = f64::from(kl.clone().detach().into_scalar::<f32>());
        loss = loss + kl * (penalty.coef * policy_coef);
    }
    let mut bc_loss = 0.0;
    if let Some((demo_obs, demo_actions, coef)) = mb.demos.as_ref().filter(|_| first_shard) {
        let rows = demo_obs.len() / od;
        let terms = model.policy_terms(tensor2(demo_obs.clone(), rows, od, device), tensor2(demo_actions.clone(), rows, ad, device));
        let nll = terms.log_prob.mean().neg();
        bc_loss = f64::from(nll.clone().detach().into_scalar::<f32>());
        loss = loss + nll * (coef * policy_coef);
    }
    let out = ShardOut {
        new_log_probs: to_vec(log_probs.detach()),
        policy_loss: f64::from(policy_loss.into_scalar::<f32>()),
        value_loss: f64::from(value_loss.into_scalar::<f32>()),
        entropy: f64::from(entropy_sum.into_scalar::<f32>()),
        prior_kl,
        bc_loss,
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
    let prior = options.prior.as_ref();
    // The demonstrations in an order of their own; nothing is drawn without them.
    let mut demo_order: Vec<usize> = Vec::new();
    let mut demo_cursor = 0;
    if let Some(bc) = &options.bc {
        demo_order = (0..bc.obs.len() / batch.obs_dim).collect();
        rng.shuffle(&mut demo_order);
    }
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
                demos: options.bc.as_ref().filter(|_| !demo_order.is_empty()).map(|bc| {
                    let rows: Vec<usize> = (0..chunk.len()).map(|i| demo_order[(demo_cursor + i) % demo_order.len()]).collect();
                    demo_cursor = (demo_cursor + chunk.len()) % demo_order.len();
                    let (od, ad) = (batch.obs_dim, batch.act_dim);
                    (praxis_policy::math::gather_rows(bc.obs, od, &rows), praxis_policy::math::gather_rows(bc.actions, ad, &rows), bc.coef)
                }),
            };
            let (mut grads, outs) = parallel::gradients(&model, mb.rows, options.threads, |model, range| {
                shard_loss(model, &mb, range, batch, config, prior, options.policy_coef, device)
            });
            let new_log_probs: Vec<f32> = outs.iter().flat_map(|out| out.new_log_probs.iter().copied()).collect();
            let kl = math::approx_kl(&new_log_probs, &mb.old_log_probs);
            stats.approx_kl += kl;
            stats.clip_fraction += math::clip_fraction(&new_log_probs, &mb.old_log_probs, config.clip);
            for out in &outs {
                stats.policy_loss += out.policy_loss;
                stats.value_loss += out.value_loss;
                stats.entropy += out.entropy;
                stats.prior_kl += out.prior_kl;
                stats.bc_loss += out.bc_loss;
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
            &mut stats.prior_kl,
            &mut stats.bc_loss,
        ] {
            *value /= count;
        }
    }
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

    /// The BC term's loss is the plain mean −log N(a; μ(s), σ) over the demonstrations,
    /// and its gradient pulls the policy towards them where the surrogate is silent.
    #[test]
    fn the_bc_term_is_the_mean_negative_log_likelihood_of_the_demonstrations_and_pulls_towards_them() {
        let device = Device::flex().autodiff();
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
        let bc = BcTerm { obs: &demo_obs, actions: &demo_actions, coef: 1.0 };
        let options = Options { bc: Some(bc), ..Options::of(&config, 1) };
        let mut optimizer = AdamConfig::new().init();
        let (model, stats) = update_with(model, &mut optimizer, &batch, &config, options, &mut Rng::new(0), &device);
        assert!((stats.bc_loss - reference).abs() < 1e-5, "{} against {reference}", stats.bc_loss);
        let config = PpoConfig { update_epochs: 30, ..config };
        let bc = BcTerm { obs: &demo_obs, actions: &demo_actions, coef: 1.0 };
        let options = Options { bc: Some(bc), ..Options::of(&config, 1) };
        let (model, later) = update_with(model, &mut optimizer, &batch, &config, options, &mut Rng::new(0), &device);
        let after = to_vec(model.policy.mean.forward(tensor2(demo_obs, 2, 2, &device)));
        assert!(later.bc_loss < stats.bc_loss, "the demonstrations grow likelier: {} → {}", stats.bc_loss, later.bc_loss);
        assert!(after.iter().zip(&means).all(|(a, m)| (a - 0.8).abs() < (m - 0.8).abs()), "{means:?} → {after:?}");
    }
}
