//! Soft actor-critic (`sac`; Haarnoja et al., 2018, "Soft Actor-Critic Algorithms and
//! Applications", Algorithm 1): the off-policy counterpart of `ppo`, on the same epoch
//! protocol. The actors collect each epoch with one frozen actor; the learner appends the
//! epoch's transitions to its replay buffer ([`crate::replay`]) and takes
//! round(`updates_per_step` × the epoch's env steps) gradient steps on minibatches drawn
//! uniformly from it (none until it holds `learning_starts`), then publishes the actor.
//!
//! One gradient step, in the paper's order:
//! 1. the critics: y = r + γ (1 − d) (min_i Q̄_i(s′, a′) − α log π(a′ | s′)), a′ ~ π(· | s′),
//!    and L_Q = Σ_i mean (Q_i(s, a) − y)² ([`critic_target`]);
//! 2. the actor: L_π = mean (α log π(ã | s) − min_i Q_i(s, ã)), ã the reparameterised
//!    sample ([`actor_loss`]);
//! 3. the temperature: L_α = −mean log α · (log π(ã | s) + H̄), H̄ = `target_entropy_per_dim`
//!    × act_dim ([`temperature_gradient`]);
//! 4. the targets: θ̄ ← τ θ + (1 − τ) θ̄ ([`polyak`]).
//!
//! Observations are not normalised (the normaliser the actors receive is the identity,
//! clipping at ±5): statistics that move would change the meaning of the transitions
//! already in the buffer. It acts with the flat acting shape and a `squashed` weight
//! section (`praxis_policy::frozen::SquashedActing`).
//!
//! Checkpoint records: `sac_actor.bpk`, `sac_critics.bpk`, `sac_targets.bpk`,
//! `sac_temperature.bpk`, their optimizers' `*_optimizer.bpk`, `sac.json` (counters) and
//! the replay buffer (`replay.json` and one shared block file per epoch it holds).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, SacConfig, TaskInfo};
use praxis_proto::frame::Segment;
use serde::{Deserialize, Serialize};

use super::{Algorithm, EpochUpdate, Record, load_record, optimizer_bytes, read_json};
use crate::checkpoint::SharedFile;
use crate::error::AlgoError;
use crate::nets::{self, Mlp, NetError, SquashedPolicy, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::replay::{self, ReplayBuffer, Sample};
use crate::rng::Rng;
use crate::trajectory::{self, EpisodeTracker, Piece};

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::Sac];

/// The learner of a `sac` run.
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn Algorithm>, AlgoError> {
    Ok(Box::new(Sac::new(config, device)))
}

/// Twin Q critics, each an MLP of (s, a) → Q.
#[derive(Module, Debug)]
pub struct TwinQ {
    pub q1: Mlp,
    pub q2: Mlp,
}

impl TwinQ {
    pub fn new(obs_dim: usize, act_dim: usize, hidden: usize, device: &Device) -> Self {
        Self { q1: Mlp::new(obs_dim + act_dim, hidden, 1, 1.0, device), q2: Mlp::new(obs_dim + act_dim, hidden, 1, 1.0, device) }
    }

    /// (Q₁, Q₂) of rows (s, a), each `[batch]`.
    pub fn forward(&self, obs: Tensor<2>, actions: Tensor<2>) -> (Tensor<1>, Tensor<1>) {
        let input = Tensor::cat(vec![obs, actions], 1);
        (self.q1.forward(input.clone()).squeeze_dim::<1>(1), self.q2.forward(input).squeeze_dim::<1>(1))
    }
}

/// The learnt temperature, as log α (`[1]`).
#[derive(Module, Debug)]
pub struct Temperature {
    pub log_alpha: Param<Tensor<1>>,
}

/// The soft Bellman target of each row: `r + γ (1 − d) (min(q̄₁, q̄₂) − α log π(a′ | s′))`.
///
/// # Shapes
/// every argument `[batch]` → `[batch]`
pub fn critic_target(
    rewards: Tensor<1>,
    dones: Tensor<1>,
    q1_next: Tensor<1>,
    q2_next: Tensor<1>,
    next_log_prob: Tensor<1>,
    alpha: f64,
    gamma: f64,
) -> Tensor<1> {
    let soft_value = q1_next.min_pair(q2_next) - next_log_prob * alpha;
    rewards + (dones.neg() + 1.0) * soft_value * gamma
}

/// The critics' loss: `mean (q₁ − y)² + mean (q₂ − y)²`.
pub fn critic_loss(q1: Tensor<1>, q2: Tensor<1>, target: Tensor<1>) -> Tensor<1> {
    (q1 - target.clone()).square().mean() + (q2 - target).square().mean()
}

/// The actor's loss: `mean (α log π(ã | s) − min(q₁(s, ã), q₂(s, ã)))`.
pub fn actor_loss(log_prob: Tensor<1>, q1: Tensor<1>, q2: Tensor<1>, alpha: f64) -> Tensor<1> {
    (log_prob * alpha - q1.min_pair(q2)).mean()
}

/// ∂L_α/∂log α of `L_α = −mean log α · (log π + H̄)`: `−mean (log π + H̄)`, so α falls
/// while the policy's entropy (−log π) is above the target H̄ and rises below it.
pub fn temperature_gradient(log_probs: &[f32], target_entropy: f64) -> f64 {
    -log_probs.iter().map(|&l| f64::from(l) + target_entropy).sum::<f64>() / log_probs.len().max(1) as f64
}

/// Collects a module's float parameters, flattened, in visiting order.
struct Flatten(Vec<Tensor<1>>);

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let n = value.shape().num_elements();
        self.0.push(value.reshape([n]));
    }
}

/// Maps each float parameter of a module of the same structure to `τ θ + (1 − τ) θ̄`.
struct Average {
    online: std::vec::IntoIter<Tensor<1>>,
    tau: f64,
}

impl ModuleMapper for Average {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, target, mapper) = param.consume();
        let online = self.online.next().expect("the target has the online module's structure");
        let online: Tensor<D> = online.reshape(target.shape());
        Param::from_mapped_value(id, target * (1.0 - self.tau) + online * self.tau, mapper)
    }
}

/// Polyak averaging of `target` (on the plain device) towards `online` (same structure,
/// either device): each parameter θ̄ ← τ θ + (1 − τ) θ̄.
pub fn polyak<M: Module>(target: M, online: &M, tau: f64) -> M {
    let mut flat = Flatten(Vec::new());
    online.visit(&mut flat);
    let online: Vec<Tensor<1>> = flat.0.into_iter().map(Tensor::inner).collect();
    target.map(&mut Average { online: online.into_iter(), tau })
}

/// The transitions of an epoch's pieces as replay rows `s | a | r | done | s′`, with
/// observations as the policy reads them (`normaliser` applied). Within a piece s′ is the
/// next step's observation; a piece's last step takes its bootstrap observation (a time
/// limit, the epoch's end or a gap: done = 0) or ends its episode by termination (done =
/// 1, s′ its own s, never read).
pub fn transitions(pieces: &[Piece], task: TaskInfo, normaliser: &ObsNormaliser) -> Vec<f32> {
    let (od, ad) = (task.obs_dim, task.act_dim);
    let mut rows = Vec::with_capacity(pieces.iter().map(Piece::steps).sum::<usize>() * (2 * od + ad + 2));
    for piece in pieces {
        let steps = piece.steps();
        let mut obs = piece.obs.clone();
        normaliser.apply(&mut obs);
        let last_next = piece.bootstrap_obs.as_ref().map(|next| {
            let mut next = next.clone();
            normaliser.apply(&mut next);
            next
        });
        for t in 0..steps {
            let s = &obs[t * od..(t + 1) * od];
            let (next, done): (&[f32], f32) = if t + 1 < steps {
                (&obs[(t + 1) * od..(t + 2) * od], 0.0)
            } else {
                match &last_next {
                    Some(next) => (next, 0.0),
                    None => (s, 1.0),
                }
            };
            rows.extend_from_slice(s);
            rows.extend_from_slice(&piece.actions[t * ad..(t + 1) * ad]);
            rows.push(piece.rewards[t]);
            rows.push(done);
            rows.extend_from_slice(next);
        }
    }
    rows
}

/// `sac.json`: the counters a resume continues.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Counters {
    /// Epochs appended to the buffer (the next block's number).
    epochs: u32,
    gradient_steps: u64,
}

/// Sums over an epoch's gradient steps, for the epoch's means.
#[derive(Debug, Default)]
struct StepSums {
    steps: u64,
    critic_loss: f64,
    actor_loss: f64,
    alpha_loss: f64,
    log_prob: f64,
    q: f64,
}

pub struct Sac {
    config: SacConfig,
    task: TaskInfo,
    device: Device,
    /// Present between updates (a step consumes and returns each).
    actor: Option<SquashedPolicy>,
    critics: Option<TwinQ>,
    temperature: Option<Temperature>,
    /// On the inner (plain) device: they are never differentiated.
    targets: TwinQ,
    actor_optimizer: ModuleOptimizer,
    critic_optimizer: ModuleOptimizer,
    temperature_optimizer: ModuleOptimizer,
    buffer: ReplayBuffer,
    normaliser: ObsNormaliser,
    counters: Counters,
}

fn adam() -> ModuleOptimizer {
    AdamConfig::new().init()
}

impl Sac {
    pub fn new(config: &RunConfig, device: &Device) -> Self {
        let task = config.task_info();
        let sac = config.sac.clone();
        let hidden = sac.hidden as usize;
        let actor = SquashedPolicy::new(task.obs_dim, task.act_dim, hidden, device);
        let critics = TwinQ::new(task.obs_dim, task.act_dim, hidden, device);
        let temperature = Temperature { log_alpha: Param::from_tensor(Tensor::<1>::from_floats([sac.init_alpha.ln() as f32], device)) };
        nets::materialize(&actor);
        nets::materialize(&critics);
        let targets = critics.valid();
        Self {
            task,
            device: device.clone(),
            actor: Some(actor),
            critics: Some(critics),
            temperature: Some(temperature),
            targets,
            actor_optimizer: adam(),
            critic_optimizer: adam(),
            temperature_optimizer: adam(),
            buffer: ReplayBuffer::new(task.obs_dim, task.act_dim, sac.buffer_size as usize),
            normaliser: ObsNormaliser::new(task.obs_dim),
            counters: Counters::default(),
            config: sac,
        }
    }

    fn actor(&self) -> &SquashedPolicy {
        self.actor.as_ref().expect("the actor should be present between updates")
    }

    fn alpha(&self) -> f64 {
        let temperature = self.temperature.as_ref().expect("the temperature should be present between updates");
        f64::from(to_vec(temperature.log_alpha.val())[0]).exp()
    }

    /// Standard normal noise `[rows, act]` from `rng`, row by row.
    fn noise(&self, rows: usize, rng: &mut Rng, device: &Device) -> Tensor<2> {
        let ad = self.task.act_dim;
        tensor2((0..rows * ad).map(|_| rng.normal() as f32).collect(), rows, ad, device)
    }

    /// One gradient step on `batch` (critics, actor, temperature, targets), adding to `sums`.
    fn step(&mut self, batch: &Sample, rng: &mut Rng, sums: &mut StepSums) {
        let (b, od, ad) = (batch.rewards.len(), self.task.obs_dim, self.task.act_dim);
        let lr = self.config.learning_rate;
        let inner = self.device.clone().inner();
        let alpha = self.alpha();

        // 1. The critics, towards the soft target of the target networks.
        let next_obs = tensor2(batch.next_obs.clone(), b, od, &inner);
        let (next_actions, next_log_prob) = self.actor().valid().sample(next_obs.clone(), self.noise(b, rng, &inner));
        let (q1_next, q2_next) = self.targets.forward(next_obs, next_actions);
        let rewards = Tensor::<1>::from_floats(batch.rewards.as_slice(), &inner);
        let dones = Tensor::<1>::from_floats(batch.dones.as_slice(), &inner);
        let target = critic_target(rewards, dones, q1_next, q2_next, next_log_prob, alpha, self.config.gamma);
        let target = Tensor::from_inner(target);
        let obs = tensor2(batch.obs.clone(), b, od, &self.device);
        let actions = tensor2(batch.actions.clone(), b, ad, &self.device);
        let critics = self.critics.take().expect("the critics should be present between updates");
        let (q1, q2) = critics.forward(obs.clone(), actions);
        sums.q += f64::from(to_vec(q1.clone().detach().mean())[0]);
        let loss = critic_loss(q1, q2, target);
        sums.critic_loss += f64::from(to_vec(loss.clone().detach())[0]);
        let grads = GradientsParams::from_grads(loss.backward(), &critics);
        let critics = self.critic_optimizer.step(lr, critics, grads);

        // 2. The actor, through the updated critics (only its own parameters step).
        let actor = self.actor.take().expect("the actor should be present between updates");
        let (sampled, log_prob) = actor.sample(obs.clone(), self.noise(b, rng, &self.device));
        let (q1_pi, q2_pi) = critics.forward(obs, sampled);
        let log_probs = to_vec(log_prob.clone().detach());
        sums.log_prob += log_probs.iter().map(|&l| f64::from(l)).sum::<f64>() / b as f64;
        let loss = actor_loss(log_prob, q1_pi, q2_pi, alpha);
        sums.actor_loss += f64::from(to_vec(loss.clone().detach())[0]);
        let grads = GradientsParams::from_grads(loss.backward(), &actor);
        self.actor = Some(self.actor_optimizer.step(lr, actor, grads));

        // 3. The temperature, towards the target entropy.
        let target_entropy = self.config.target_entropy_per_dim * ad as f64;
        let temperature = self.temperature.take().expect("the temperature should be present between updates");
        let slope = temperature_gradient(&log_probs, target_entropy);
        sums.alpha_loss += -(alpha.ln()) * -slope;
        self.temperature = Some(if self.config.autotune {
            let loss = temperature.log_alpha.val().sum() * slope;
            let grads = GradientsParams::from_grads(loss.backward(), &temperature);
            self.temperature_optimizer.step(lr, temperature, grads)
        } else {
            temperature
        });

        // 4. The targets.
        let targets = std::mem::replace(&mut self.targets, TwinQ { q1: critics.q1.valid(), q2: critics.q2.valid() });
        self.targets = polyak(targets, &critics, self.config.tau);
        self.critics = Some(critics);
        self.counters.gradient_steps += 1;
        sums.steps += 1;
    }
}

impl Algorithm for Sac {
    fn aux_dim(&self) -> usize {
        0
    }

    fn sections(&self, _total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        Ok(vec![("squashed".into(), nets::to_bytes(self.actor())?), ("obs_norm".into(), self.normaliser.to_bytes())])
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let (pieces, ends) = trajectory::rebuild(segments);
        let episodes = tracker.add_epoch(&pieces, &ends);
        let rows = transitions(&pieces, self.task, &self.normaliser);
        let new = rows.len() / self.buffer.width();
        self.counters.epochs += 1;
        self.buffer.push_epoch(self.counters.epochs, rows);
        let steps = if (self.buffer.len() as u64) < self.config.learning_starts.max(1) {
            0
        } else {
            (new as f64 * self.config.updates_per_step).round() as u64
        };
        let mut sums = StepSums::default();
        for _ in 0..steps {
            let batch = self.buffer.sample(self.config.batch_size as usize, rng);
            self.step(&batch, rng, &mut sums);
        }
        let per_step = |sum: f64| if sums.steps == 0 { 0.0 } else { sum / sums.steps as f64 };
        let mut scalars = BTreeMap::new();
        scalars.insert("losses/critic_loss".into(), per_step(sums.critic_loss));
        scalars.insert("losses/actor_loss".into(), per_step(sums.actor_loss));
        scalars.insert("losses/alpha_loss".into(), per_step(sums.alpha_loss));
        scalars.insert("losses/entropy".into(), -per_step(sums.log_prob));
        scalars.insert("sac/alpha".into(), self.alpha());
        scalars.insert("sac/q_mean".into(), per_step(sums.q));
        scalars.insert("sac/gradient_steps".into(), sums.steps as f64);
        scalars.insert("sac/buffer_transitions".into(), self.buffer.len() as f64);
        EpochUpdate { scalars, episodes, histograms: BTreeMap::new() }
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let critics = self.critics.as_ref().expect("the critics should be present between updates");
        let temperature = self.temperature.as_ref().expect("the temperature should be present between updates");
        let (replay_record, _) = self.buffer.records();
        Ok(vec![
            ("sac_actor.bpk".into(), nets::to_bytes(self.actor())?),
            ("sac_critics.bpk".into(), nets::to_bytes(critics)?),
            ("sac_targets.bpk".into(), nets::to_bytes(&self.targets)?),
            ("sac_temperature.bpk".into(), nets::to_bytes(temperature)?),
            ("sac_actor_optimizer.bpk".into(), optimizer_bytes(&self.actor_optimizer)?),
            ("sac_critic_optimizer.bpk".into(), optimizer_bytes(&self.critic_optimizer)?),
            ("sac_temperature_optimizer.bpk".into(), optimizer_bytes(&self.temperature_optimizer)?),
            ("sac.json".into(), serde_json::to_vec_pretty(&self.counters).expect("the counters should serialise")),
            (replay::RECORD_FILE.into(), replay_record),
        ])
    }

    fn shared_records(&self) -> Vec<SharedFile> {
        self.buffer.records().1
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let counters: Counters = read_json(dir, "sac.json")?;
        let buffer = self.buffer.restore(dir)?;
        let actor = load_record(self.actor.take().expect("the actor should be present"), dir, "sac_actor")?;
        let critics = load_record(self.critics.take().expect("the critics should be present"), dir, "sac_critics")?;
        let temperature = load_record(self.temperature.take().expect("the temperature should be present"), dir, "sac_temperature")?;
        let targets = load_record(critics.valid(), dir, "sac_targets")?;
        let read = |name: &str| crate::checkpoint::read_optimizer(dir, name, adam());
        (self.actor_optimizer, self.critic_optimizer, self.temperature_optimizer) =
            (read("sac_actor_optimizer")?, read("sac_critic_optimizer")?, read("sac_temperature_optimizer")?);
        (self.actor, self.critics, self.temperature, self.targets) = (Some(actor), Some(critics), Some(temperature), targets);
        (self.buffer, self.counters) = (buffer, counters);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t1(values: &[f32]) -> Tensor<1> {
        Tensor::<1>::from_floats(values, &Device::flex())
    }

    #[test]
    fn the_critic_target_and_losses_match_the_reference() {
        let (r, d, q1n, q2n, lpn) = ([1.0f32, 0.0, 0.5], [0.0f32, 1.0, 0.0], [2.0f32, 3.0, -1.0], [1.5f32, 4.0, -0.5], [-1.2f32, 0.3, 2.0]);
        let (alpha, gamma) = (0.2, 0.9);
        let got = to_vec(critic_target(t1(&r), t1(&d), t1(&q1n), t1(&q2n), t1(&lpn), alpha, gamma));
        for i in 0..3 {
            let soft = f64::from(q1n[i].min(q2n[i])) - alpha * f64::from(lpn[i]);
            let want = f64::from(r[i]) + gamma * (1.0 - f64::from(d[i])) * soft;
            assert!((f64::from(got[i]) - want).abs() < 1e-6, "row {i}: {got:?} vs {want}");
        }
        assert_eq!(got[1], 0.0, "a terminal transition does not bootstrap");
        let (q1, q2, y) = ([1.0f32, 2.0, 0.0], [0.5f32, 2.5, -1.0], [1.5f32, 2.0, 0.5]);
        let want: f64 = (0..3).map(|i| f64::from(q1[i] - y[i]).powi(2) + f64::from(q2[i] - y[i]).powi(2)).sum::<f64>() / 3.0;
        assert!((f64::from(to_vec(critic_loss(t1(&q1), t1(&q2), t1(&y)))[0]) - want).abs() < 1e-6);
        let lp = [-1.0f32, 0.5, 2.0];
        let want: f64 = (0..3).map(|i| alpha * f64::from(lp[i]) - f64::from(q1[i].min(q2[i]))).sum::<f64>() / 3.0;
        assert!((f64::from(to_vec(actor_loss(t1(&lp), t1(&q1), t1(&q2), alpha))[0]) - want).abs() < 1e-6);
    }

    #[test]
    fn the_temperature_falls_above_the_target_entropy_and_rises_below_it() {
        // log π = −3 on average: entropy 3 above a target of −2 → gradient −(−3 − 2) = 5, α falls.
        let slope = temperature_gradient(&[-2.0, -4.0], -2.0);
        assert!((slope - 5.0).abs() < 1e-12, "{slope}");
        // log π = 3: entropy −3 below the target −2 → gradient −1, α rises.
        assert!((temperature_gradient(&[1.0, 5.0], -2.0) + 1.0).abs() < 1e-12);
        // Through burn's Adam: one step moves log α against the slope, by the learning rate.
        let device = Device::flex().autodiff();
        let temperature = Temperature { log_alpha: Param::from_tensor(Tensor::<1>::from_floats([0.0], &device)) };
        let loss = temperature.log_alpha.val().sum() * slope;
        let grads = GradientsParams::from_grads(loss.backward(), &temperature);
        let stepped = adam().step(0.01, temperature, grads);
        let log_alpha = to_vec(stepped.log_alpha.val())[0];
        assert!((log_alpha + 0.01).abs() < 1e-5, "{log_alpha}");
    }

    #[test]
    fn the_soft_target_update_moves_each_parameter_by_tau() {
        let device = Device::flex().autodiff();
        let _seeded = nets::seed(&device, 7);
        let online = TwinQ::new(3, 2, 4, &device);
        let target = TwinQ::new(3, 2, 4, &device).valid();
        let params = |m: &TwinQ| {
            let mut flat = Flatten(Vec::new());
            m.visit(&mut flat);
            flat.0.into_iter().flat_map(to_vec).collect::<Vec<f32>>()
        };
        let (before, towards) = (params(&target), params(&online));
        let after = params(&polyak(target, &online, 0.25));
        assert_eq!(after.len(), before.len());
        for ((a, b), o) in after.iter().zip(&before).zip(&towards) {
            assert!((a - (0.75 * b + 0.25 * o)).abs() < 1e-6);
        }
        assert!(before.iter().zip(&towards).any(|(b, o)| (b - o).abs() > 1e-3), "the test needs two different modules");
    }

    #[test]
    fn transitions_chain_within_a_piece_and_end_by_bootstrap_or_termination() {
        let task = TaskInfo { obs_dim: 1, act_dim: 1, ..praxis_proto::config::Task::Reach.info() };
        let piece = |bootstrap: Option<Vec<f32>>| Piece {
            actor_id: 0,
            env_id: 0,
            episode_id: 1,
            obs: vec![1.0, 2.0, 3.0],
            actions: vec![0.1, 0.2, 0.3],
            log_probs: vec![0.0; 3],
            rewards: vec![0.0, 0.0, 1.0],
            bootstrap_obs: bootstrap,
        };
        let normaliser = ObsNormaliser::new(1);
        let rows = transitions(&[piece(Some(vec![4.0])), piece(None)], task, &normaliser);
        #[rustfmt::skip]
        let want = vec![
            1.0, 0.1, 0.0, 0.0, 2.0,  2.0, 0.2, 0.0, 0.0, 3.0,  3.0, 0.3, 1.0, 0.0, 4.0,
            1.0, 0.1, 0.0, 0.0, 2.0,  2.0, 0.2, 0.0, 0.0, 3.0,  3.0, 0.3, 1.0, 1.0, 3.0,
        ];
        assert_eq!(rows, want);
    }
}
