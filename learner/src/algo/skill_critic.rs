//! Skill-Critic (`skill_critic`; Hao et al., 2024, "Skill-Critic: Refining Learned Skills
//! for Hierarchical Reinforcement Learning"): SAC on both levels of the skill hierarchy,
//! each held towards its pretrained prior. The high level is SPiRL's ([`PriorSac`]: π_h(z | s)
//! from the skill prior, critics Q_h(s, z), α_h towards δ_h). The low level fine-tunes the
//! skill decoder's action distribution, π_l(a | s, z) = N(tanh(dec(s, z)), σ²) with the
//! decoder initialised from the pretrained one and σ fixed, with its own critics
//! Q_l(s, z, k, a) (k the step within the skill, one-hot), its temperature α_l towards δ_l,
//! and the divergence KL(π_l(· | s, z) ‖ N(tanh(dec₀(s, z)), σ²)) from the frozen pretrained
//! decoder ([`low_kl`]) in place of the entropy.
//!
//! The low level's target follows the authors' code (`src/agents/ll_agent.py`,
//! `_compute_ll_q_target`): with β = 1 where the next step begins a new skill,
//!
//!   U = (1 − β) (min_i Q̄_l,i(s′, z, k′, a′) − α_l KL′) + β (min_i Q̄_h,i(s′, z″) − α_l KL′),
//!   y_l = r + γ (1 − d) U,  a′ ~ π_l(· | s′, z),  z″ ~ π_h(· | s′),
//!
//! ([`low_target`]). Per HL transition each level takes one gradient step (the code's
//! `update_iterations = 1` of both), the high level first. With `sac.warm_start_epochs` =
//! N > 0 the first N epochs train the high level and the low level's critics only (the
//! code's `HL_TRAIN` stage); the DSR paper removes that warm start, and so does the default.
//!
//! Checkpoint records: the high level's (`high_*.bpk`), the low level's (`low_*.bpk`),
//! `skill_critic.json` (counters) and both replay buffers (`replay.json` of the high
//! level; the low level's under `low/`, see [`LOW_PREFIX`]).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, SacConfig};
use praxis_proto::frame::{Aux, Segment};
use praxis_proto::weights::f32s_to_bytes;
use serde::{Deserialize, Serialize};

use super::sac::{Temperature, TwinQ, polyak};
use super::spirl_sac::{PriorSac, StepSums, alpha_of, gradient_steps, load_skills, temperature, temperature_gradient, transitions};
use super::{Algorithm, EpochUpdate, Record, load_record, optimizer_bytes, read_json};
use crate::checkpoint::SharedFile;
use crate::error::AlgoError;
use crate::nets::{self, Mlp, NetError, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::replay::{ReplayBuffer, Sample};
use crate::rng::Rng;
use crate::trajectory::{self, EpisodeTracker, SegmentGroup};
use praxis_policy::hier::{HierSpec, LowMode, Mix, decode};

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::SkillCritic];

/// The learner of a `skill_critic` run.
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn Algorithm>, AlgoError> {
    Ok(Box::new(SkillCritic::new(config, device)?))
}

/// KL(N(μ, σ²) ‖ N(μ₀, σ²)) per row for a shared diagonal σ = exp(`log_std`):
/// `Σ_d (μ_d − μ₀_d)² / (2 σ_d²)`. The low level's policy and its prior share σ, so this is
/// its divergence from the pretrained decoder.
///
/// # Shapes
/// `mean`, `prior_mean`: `[batch, act]` → `[batch]`
pub fn low_kl(mean: Tensor<2>, prior_mean: Tensor<2>, log_std: &[f32]) -> Tensor<1> {
    let [_, act] = mean.dims();
    let inverse_two_var: Vec<f32> = log_std.iter().map(|&s| 0.5 / (2.0 * s).exp()).collect();
    let weights = Tensor::<1>::from_floats(inverse_two_var.as_slice(), &mean.device()).reshape([1, act]);
    ((mean - prior_mean).square() * weights).sum_dim(1).squeeze_dim::<1>(1)
}

/// The low level's target `r + γ (1 − d) ((1 − β) q_low + β q_high)`, where `q_low` and
/// `q_high` already carry `− α_l KL′`.
///
/// # Shapes
/// every argument `[batch]` → `[batch]`
pub fn low_target(rewards: Tensor<1>, dones: Tensor<1>, switch: Tensor<1>, q_low: Tensor<1>, q_high: Tensor<1>, gamma: f64) -> Tensor<1> {
    let mixed = q_low * (switch.clone().neg() + 1.0) + q_high * switch;
    rewards + (dones.neg() + 1.0) * mixed * gamma
}

/// The low-level transitions of an epoch's segment groups as replay rows, observations
/// normalised: the "observation" is s | z | one-hot(k) (k the step within its skill, of
/// `horizon`), the action the executed a, and s′ | z | one-hot(k′) with k′ = k + 1 within
/// the segment and 0 after its last step (a new skill begins: β = 1).
pub fn low_transitions(groups: &[SegmentGroup], aux: Aux, obs_dim: usize, horizon: usize, normaliser: &ObsNormaliser) -> Vec<f32> {
    let (od, ad) = (obs_dim, aux.act);
    let mut rows = Vec::new();
    let one_hot = |k: usize| (0..horizon).map(move |i| if i == k { 1.0 } else { 0.0 });
    for segment in groups.iter().flat_map(|g| &g.segments) {
        let steps = segment.steps();
        let z = aux.z(&segment.aux[..aux.dim()]).to_vec();
        let mut obs = segment.obs.clone();
        let mut last = segment.next_obs.clone();
        normaliser.apply(&mut obs);
        normaliser.apply(&mut last);
        for t in 0..steps {
            let next = if t + 1 < steps { &obs[(t + 1) * od..(t + 2) * od] } else { &last[..] };
            rows.extend_from_slice(&obs[t * od..(t + 1) * od]);
            rows.extend_from_slice(&z);
            rows.extend(one_hot(t.min(horizon - 1)));
            rows.extend_from_slice(&segment.actions[t * ad..(t + 1) * ad]);
            rows.push(segment.rewards[t]);
            rows.push(if t + 1 == steps && segment.terminated() { 1.0 } else { 0.0 });
            rows.extend_from_slice(next);
            rows.extend_from_slice(&z);
            rows.extend(one_hot(if t + 1 < steps { t + 1 } else { 0 }));
        }
    }
    rows
}

/// `skill_critic.json`: the counters a resume continues.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Counters {
    epochs: u32,
    gradient_steps: u64,
}

/// The prefix of the low level's replay files in a checkpoint.
pub const LOW_PREFIX: &str = "low-";

fn adam() -> ModuleOptimizer {
    AdamConfig::new().init()
}

/// Skill-Critic's low level.
struct LowSac {
    obs_dim: usize,
    latent: usize,
    horizon: usize,
    act_dim: usize,
    settings: SacConfig,
    /// σ of the policy and of its prior, fixed.
    log_std: Vec<f32>,
    /// The pretrained decoder, frozen, on the plain device.
    prior: Mlp,
    /// The decoder being refined.
    actor: Option<Mlp>,
    critics: Option<TwinQ>,
    temperature: Option<Temperature>,
    targets: TwinQ,
    actor_optimizer: ModuleOptimizer,
    critic_optimizer: ModuleOptimizer,
    temperature_optimizer: ModuleOptimizer,
    device: Device,
}

impl LowSac {
    /// The columns s | z of a row-major `[b, od + l + H]` input.
    fn obs_z(&self, x: Tensor<2>) -> Tensor<2> {
        let [b, _] = x.dims();
        x.slice([0..b, 0..self.obs_dim + self.latent])
    }

    /// A reparameterised sample of π_l on rows `x` (s | z | k) and its KL from the prior.
    fn sample(&self, actor: &Mlp, x: Tensor<2>, noise: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let obs_z = self.obs_z(x);
        let mean = decode(actor, obs_z.clone());
        let prior_mean = decode(&self.prior, obs_z.inner());
        let kl = low_kl(mean.clone(), prior_mean, &self.log_std);
        let sigma = Tensor::<1>::from_floats(self.log_std.iter().map(|s| s.exp()).collect::<Vec<_>>().as_slice(), &mean.device());
        let [b, a] = mean.dims();
        (mean + sigma.reshape([1, a]).expand([b, a]) * noise, kl)
    }

    /// One gradient step on `batch`: the temperature and the policy when `train_policy`, the
    /// critics towards the option-style target through `high`, then the targets.
    fn step(&mut self, batch: &Sample, high: &PriorSac, train_policy: bool, rng: &mut Rng, sums: &mut StepSums) {
        let (b, ad, width) = (batch.rewards.len(), self.act_dim, self.obs_dim + self.latent + self.horizon);
        let lr = self.settings.learning_rate;
        let inner = self.device.clone().inner();
        let noise = |rng: &mut Rng, n: usize, device: &Device| tensor2((0..b * n).map(|_| rng.normal() as f32).collect(), b, n, device);
        let x = tensor2(batch.obs.clone(), b, width, &self.device);
        let mut actor = self.actor.take().expect("the low-level actor should be present between updates");
        let critics = self.critics.take().expect("the low-level critics should be present between updates");
        let mut temperature = self.temperature.take().expect("the low-level temperature should be present between updates");
        if train_policy {
            // 1. The temperature, towards δ_l; 2. the policy, through the critics.
            let (action, kl) = self.sample(&actor, x.clone(), noise(rng, ad, &self.device));
            let kls = to_vec(kl.clone().detach());
            if self.settings.autotune {
                let slope = temperature_gradient(&kls, alpha_of(&temperature), self.settings.target_divergence);
                let loss = temperature.log_alpha.val().sum() * slope;
                let grads = GradientsParams::from_grads(loss.backward(), &temperature);
                temperature = self.temperature_optimizer.step(lr, temperature, grads);
            }
            let alpha = alpha_of(&temperature);
            let (q1, q2) = critics.forward(x.clone(), action);
            let loss = (kl * alpha - q1.min_pair(q2)).mean();
            sums.actor_loss += f64::from(to_vec(loss.clone().detach())[0]);
            sums.kl += kls.iter().map(|&k| f64::from(k)).sum::<f64>() / b as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &actor);
            actor = self.actor_optimizer.step(lr, actor, grads);
        }
        let alpha = alpha_of(&temperature);

        // 3. The critics, towards U: the low level's value within a skill, the high level's
        // where a new one begins.
        let next = tensor2(batch.next_obs.clone(), b, width, &inner);
        let plain = actor.valid();
        let (next_action, next_kl) = self.sample(&plain, next.clone(), noise(rng, ad, &inner));
        let (q1_next, q2_next) = self.targets.forward(next.clone(), next_action);
        let q_low = q1_next.min_pair(q2_next) - next_kl.clone() * alpha;
        let next_obs = next.clone().slice([0..b, 0..self.obs_dim]);
        let q_high = high.target_value(next_obs, noise(rng, self.latent, &inner)) - next_kl * alpha;
        let switch: Vec<f32> = batch.next_obs.chunks_exact(width).map(|row| row[self.obs_dim + self.latent]).collect();
        let (rewards, dones, switch) = (
            Tensor::<1>::from_floats(batch.rewards.as_slice(), &inner),
            Tensor::<1>::from_floats(batch.dones.as_slice(), &inner),
            Tensor::<1>::from_floats(switch.as_slice(), &inner),
        );
        let target = Tensor::from_inner(low_target(rewards, dones, switch, q_low, q_high, self.settings.gamma));
        let actions = tensor2(batch.actions.clone(), b, ad, &self.device);
        let (q1, q2) = critics.forward(x, actions);
        sums.q += f64::from(to_vec(q1.clone().detach().mean())[0]);
        let loss = super::sac::critic_loss(q1, q2, target) * 0.5;
        sums.critic_loss += f64::from(to_vec(loss.clone().detach())[0]);
        let grads = GradientsParams::from_grads(loss.backward(), &critics);
        let critics = self.critic_optimizer.step(lr, critics, grads);

        // 4. The targets.
        let targets = std::mem::replace(&mut self.targets, TwinQ { q1: critics.q1.valid(), q2: critics.q2.valid() });
        self.targets = polyak(targets, &critics, self.settings.tau);
        (self.actor, self.critics, self.temperature) = (Some(actor), Some(critics), Some(temperature));
        sums.steps += 1;
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let critics = self.critics.as_ref().expect("the low-level critics should be present between updates");
        let temperature = self.temperature.as_ref().expect("the low-level temperature should be present between updates");
        Ok(vec![
            ("low_actor.bpk".into(), nets::to_bytes(self.actor.as_ref().expect("the low-level actor"))?),
            ("low_critics.bpk".into(), nets::to_bytes(critics)?),
            ("low_targets.bpk".into(), nets::to_bytes(&self.targets)?),
            ("low_temperature.bpk".into(), nets::to_bytes(temperature)?),
            ("low_actor_optimizer.bpk".into(), optimizer_bytes(&self.actor_optimizer)?),
            ("low_critic_optimizer.bpk".into(), optimizer_bytes(&self.critic_optimizer)?),
            ("low_temperature_optimizer.bpk".into(), optimizer_bytes(&self.temperature_optimizer)?),
        ])
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let actor = load_record(self.actor.clone().expect("the low-level actor"), dir, "low_actor")?;
        let critics = load_record(self.critics.clone().expect("the low-level critics"), dir, "low_critics")?;
        let temperature = load_record(self.temperature.clone().expect("the low-level temperature"), dir, "low_temperature")?;
        let targets = load_record(critics.valid(), dir, "low_targets")?;
        let read = |name: &str| crate::checkpoint::read_optimizer(dir, name, adam());
        (self.actor_optimizer, self.critic_optimizer, self.temperature_optimizer) =
            (read("low_actor_optimizer")?, read("low_critic_optimizer")?, read("low_temperature_optimizer")?);
        (self.actor, self.critics, self.temperature, self.targets) = (Some(actor), Some(critics), Some(temperature), targets);
        Ok(())
    }
}

pub struct SkillCritic {
    config: SacConfig,
    obs_dim: usize,
    latent: usize,
    act_dim: usize,
    horizon: usize,
    skill_hidden: usize,
    normaliser: ObsNormaliser,
    high: PriorSac,
    low: LowSac,
    high_buffer: ReplayBuffer,
    low_buffer: ReplayBuffer,
    counters: Counters,
}

impl SkillCritic {
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, AlgoError> {
        let loaded = load_skills(config, device)?;
        let m = &loaded.meta;
        let (od, latent, ad, horizon) = (m.obs_dim, m.latent_dim, m.act_dim, m.horizon);
        let sac = &config.sac;
        let high = PriorSac::new(loaded.prior(), od, latent, sac, sac.target_divergence, device);
        let low_critics = TwinQ::new(od + latent + horizon, ad, sac.hidden as usize, device);
        nets::materialize(&low_critics);
        let low = LowSac {
            obs_dim: od,
            latent,
            horizon,
            act_dim: ad,
            settings: SacConfig { target_divergence: sac.low_target_divergence, ..sac.clone() },
            log_std: vec![sac.low_log_std as f32; ad],
            prior: loaded.decoder().valid(),
            actor: Some(loaded.decoder().clone()),
            targets: low_critics.valid(),
            critics: Some(low_critics),
            temperature: Some(temperature(sac.init_alpha, device)),
            actor_optimizer: adam(),
            critic_optimizer: adam(),
            temperature_optimizer: adam(),
            device: device.clone(),
        };
        Ok(Self {
            config: sac.clone(),
            obs_dim: od,
            latent,
            act_dim: ad,
            horizon,
            skill_hidden: m.hidden,
            normaliser: loaded.normaliser.clone(),
            high,
            low,
            high_buffer: ReplayBuffer::new(od, latent, sac.buffer_size as usize),
            low_buffer: ReplayBuffer::new(od + latent + horizon, ad, sac.buffer_size as usize),
            counters: Counters::default(),
        })
    }

    fn aux(&self) -> Aux {
        Aux { latent: self.latent, act: self.act_dim }
    }
}

impl Algorithm for SkillCritic {
    fn aux_dim(&self) -> usize {
        self.aux().dim()
    }

    fn sections(&self, _total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        let spec = HierSpec {
            latent: self.latent,
            skill_hidden: self.skill_hidden,
            low_hidden: self.skill_hidden,
            low: LowMode::Direct,
            mix: Mix::Fixed { alpha: 0.0 },
            horizons: Vec::new(),
        };
        let decoder = self.low.actor.as_ref().expect("the low-level actor should be present between updates");
        Ok(vec![
            ("hier".into(), serde_json::to_vec(&spec).expect("the hier spec should serialise")),
            ("high".into(), nets::to_bytes(self.high.actor())?),
            ("decoder".into(), nets::to_bytes(decoder)?),
            ("low_log_std".into(), f32s_to_bytes(&self.low.log_std)),
            ("obs_norm".into(), self.normaliser.to_bytes()),
        ])
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let (groups, ends) = trajectory::group(segments);
        let episodes = tracker.add_groups(&groups, &ends);
        let high_rows = transitions(&groups, self.aux(), self.obs_dim, &self.normaliser);
        let low_rows = low_transitions(&groups, self.aux(), self.obs_dim, self.horizon, &self.normaliser);
        let new = high_rows.len() / self.high_buffer.width();
        self.counters.epochs += 1;
        self.high_buffer.push_epoch(self.counters.epochs, high_rows);
        self.low_buffer.push_epoch(self.counters.epochs, low_rows);
        let train_low_policy = self.counters.epochs > self.config.warm_start_epochs;
        let (mut high_sums, mut low_sums) = (StepSums::default(), StepSums::default());
        for _ in 0..gradient_steps(&self.config, &self.high_buffer, new) {
            let batch = self.high_buffer.sample(self.config.batch_size as usize, rng);
            self.high.step(&batch, rng, &mut high_sums);
            let batch = self.low_buffer.sample(self.config.batch_size as usize, rng);
            self.low.step(&batch, &self.high, train_low_policy, rng, &mut low_sums);
        }
        self.counters.gradient_steps += high_sums.steps;
        let mut scalars = BTreeMap::new();
        high_sums.scalars("high", &mut scalars);
        low_sums.scalars("low", &mut scalars);
        scalars.insert("sac/alpha".into(), self.high.alpha());
        scalars.insert("sac/low_alpha".into(), alpha_of(self.low.temperature.as_ref().expect("the low-level temperature")));
        scalars.insert("sac/gradient_steps".into(), high_sums.steps as f64);
        scalars.insert("sac/low_policy_trained".into(), f64::from(u8::from(train_low_policy)));
        scalars.insert("sac/buffer_transitions".into(), self.high_buffer.len() as f64);
        scalars.insert("sac/low_buffer_transitions".into(), self.low_buffer.len() as f64);
        EpochUpdate { scalars, episodes, histograms: BTreeMap::new() }
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let mut records = self.high.records("high")?;
        records.extend(self.low.records()?);
        records.push(("skill_critic.json".into(), serde_json::to_vec_pretty(&self.counters).expect("the counters should serialise")));
        records.push((crate::replay::RECORD_FILE.into(), self.high_buffer.records().0));
        records.push((format!("{LOW_PREFIX}{}", crate::replay::RECORD_FILE), self.low_buffer.records_named(LOW_PREFIX).0));
        Ok(records)
    }

    fn shared_records(&self) -> Vec<SharedFile> {
        let mut shared = self.high_buffer.records().1;
        shared.extend(self.low_buffer.records_named(LOW_PREFIX).1);
        shared
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let counters: Counters = read_json(dir, "skill_critic.json")?;
        let high_buffer = self.high_buffer.restore(dir)?;
        let low_buffer = self.low_buffer.restore_named(dir, LOW_PREFIX)?;
        self.high.restore(dir, "high")?;
        self.low.restore(dir)?;
        (self.high_buffer, self.low_buffer, self.counters) = (high_buffer, low_buffer, counters);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_low_level_divergence_and_target_match_the_reference() {
        let device = Device::flex();
        let (mean, prior, log_std) = ([0.5f32, -0.2, 0.1, 0.9], [0.4f32, 0.0, 0.1, 0.5], [-3.0f32, -1.0]);
        let kl = to_vec(low_kl(tensor2(mean.to_vec(), 2, 2, &device), tensor2(prior.to_vec(), 2, 2, &device), &log_std));
        for row in 0..2 {
            let (m, p) = (&mean[row * 2..row * 2 + 2], &prior[row * 2..row * 2 + 2]);
            // The general Gaussian KL with equal σ: the mean term alone.
            let want = praxis_policy::math::gaussian_kl(m, &log_std, p, &log_std);
            assert!((f64::from(kl[row]) - want).abs() < 1e-3 * (1.0 + want), "row {row}: {} vs {want}", kl[row]);
        }
        let t1 = |v: &[f32]| Tensor::<1>::from_floats(v, &device);
        let (r, d, beta, ql, qh) = ([1.0f32, 0.0, 0.5], [0.0f32, 0.0, 1.0], [0.0f32, 1.0, 1.0], [2.0f32, 3.0, 4.0], [-1.0f32, -2.0, -3.0]);
        let got = to_vec(low_target(t1(&r), t1(&d), t1(&beta), t1(&ql), t1(&qh), 0.9));
        for i in 0..3 {
            let u = (1.0 - beta[i]) * ql[i] + beta[i] * qh[i];
            let want = r[i] + 0.9 * (1.0 - d[i]) * u;
            assert!((got[i] - want).abs() < 1e-6, "row {i}: {got:?}");
        }
    }

    #[test]
    fn low_transitions_index_the_step_within_the_skill_and_switch_after_its_last() {
        use praxis_proto::frame::TERMINATED;
        let aux = Aux { latent: 1, act: 1 };
        let segment = Segment {
            policy_version: 1,
            actor_id: 0,
            env_id: 0,
            episode_id: 1,
            segment_index: 0,
            flags: TERMINATED,
            obs: vec![1.0, 2.0],
            actions: vec![0.1, 0.2],
            log_probs: vec![0.0; 2],
            rewards: vec![0.0, 1.0],
            aux: [[0.7, 0.0, 0.0, 0.0, 0.0], [0.7, 0.0, 0.0, 0.0, 0.0]].concat(),
            next_obs: vec![3.0],
        };
        let rows = low_transitions(&[SegmentGroup { segments: vec![segment] }], aux, 1, 3, &ObsNormaliser::new(1));
        #[rustfmt::skip]
        let want = vec![
            // s  z    k (one-hot of 3)   a    r    done  s′  z    k′
            1.0, 0.7, 1.0, 0.0, 0.0,     0.1, 0.0, 0.0,  2.0, 0.7, 0.0, 1.0, 0.0,
            2.0, 0.7, 0.0, 1.0, 0.0,     0.2, 1.0, 1.0,  3.0, 0.7, 1.0, 0.0, 0.0,
        ];
        assert_eq!(rows, want);
    }
}
