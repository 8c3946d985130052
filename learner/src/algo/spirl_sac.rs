//! SPiRL in its paper's form (`spirl_sac`; Pertsch et al., 2021, "Accelerating
//! Reinforcement Learning with Learned Skill Priors", Algorithm 1): SAC over the skills'
//! latent z with the entropy replaced by the divergence from the learnt skill prior
//! p(z | s), the decoder fixed. Its MDP is the skills': one transition per segment,
//! (s, z, R = Σ of the segment's rewards, s′, done), learnt from a replay buffer at each
//! epoch's boundary like `sac` ([`super::sac`]).
//!
//! One gradient step, in the SPiRL code's order (its `SACAgent.update`: temperature,
//! policy, critics, targets), with KL_s = KL(π(· | s) ‖ p(· | s)):
//! 1. the temperature: L_α = α · mean (δ − KL_s), δ = `target_divergence`
//!    ([`temperature_gradient`]);
//! 2. the policy: L_π = mean (α KL_s − min_i Q_i(s, z̃)), z̃ reparameterised;
//! 3. the critics: y = R + γ (1 − d) (min_i Q̄_i(s′, z′) − α KL_s′), z′ ~ π(· | s′),
//!    L_Q = ½ Σ_i mean (Q_i(s, z) − y)² ([`critic_target`]);
//! 4. the targets: θ̄ ← τ θ + (1 − τ) θ̄.
//!
//! π starts as the prior, as in the SPiRL code; the prior stays frozen. Both are Gaussians
//! with a state-independent σ (the skills file's prior), so KL is the closed form
//! ([`crate::nets::gaussian_kl_tensor`]). Observations keep the skills' statistics.
//!
//! Checkpoint records: `spirl_actor.bpk`, `spirl_critics.bpk`, `spirl_targets.bpk`,
//! `spirl_temperature.bpk`, their optimizers, `spirl_sac.json` (counters) and the replay
//! buffer.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, SacConfig};
use praxis_proto::frame::{Aux, Segment};
use praxis_proto::skills::SkillsFile;
use serde::{Deserialize, Serialize};

use super::sac::{Temperature, TwinQ, polyak};
use super::{Algorithm, EpochUpdate, Record, load_record, optimizer_bytes, read_json};
use crate::checkpoint::SharedFile;
use crate::error::{AlgoError, SkillsError};
use crate::nets::{self, GaussianPolicy, Mlp, NetError, gaussian_kl_tensor, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::replay::{self, ReplayBuffer, Sample};
use crate::rng::Rng;
use crate::skills;
use crate::trajectory::{self, EpisodeTracker, SegmentGroup};
use praxis_policy::hier::{HierSpec, LowMode, Mix};

/// The algos this module serves.
pub const ALGOS: &[Algo] = &[Algo::SpirlSac];

/// The learner of a `spirl_sac` run.
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn Algorithm>, AlgoError> {
    Ok(Box::new(SpirlSac::new(config, device)?))
}

/// The soft Bellman target with the prior divergence in place of the entropy:
/// `R + γ (1 − d) (min(q̄₁, q̄₂) − α KL(π(· | s′) ‖ p(· | s′)))`.
///
/// # Shapes
/// every argument `[batch]` → `[batch]`
pub fn critic_target(
    rewards: Tensor<1>,
    dones: Tensor<1>,
    q1_next: Tensor<1>,
    q2_next: Tensor<1>,
    next_kl: Tensor<1>,
    alpha: f64,
    gamma: f64,
) -> Tensor<1> {
    rewards + (dones.neg() + 1.0) * (q1_next.min_pair(q2_next) - next_kl * alpha) * gamma
}

/// ∂L_α/∂log α of the SPiRL code's `L_α = α · mean (δ − KL)`: `α · mean (δ − KL)`, so α
/// falls while the policy stays within δ of the prior and rises when it strays beyond.
pub fn temperature_gradient(kl: &[f32], alpha: f64, target_divergence: f64) -> f64 {
    alpha * kl.iter().map(|&k| target_divergence - f64::from(k)).sum::<f64>() / kl.len().max(1) as f64
}

/// The skill transitions of an epoch's segment groups as replay rows `s | z | R | done | s′`,
/// observations normalised with the skills' statistics: each segment is one, R the sum of
/// its rewards, s′ the observation after its last step, done whether it ended its episode
/// by termination.
pub fn transitions(groups: &[SegmentGroup], aux: Aux, obs_dim: usize, normaliser: &ObsNormaliser) -> Vec<f32> {
    let mut rows = Vec::new();
    for segment in groups.iter().flat_map(|g| &g.segments) {
        let mut obs = segment.obs[..obs_dim].to_vec();
        let mut next = segment.next_obs.clone();
        normaliser.apply(&mut obs);
        normaliser.apply(&mut next);
        rows.extend_from_slice(&obs);
        rows.extend_from_slice(aux.z(&segment.aux[..aux.dim()]));
        rows.push(segment.rewards.iter().sum());
        rows.push(if segment.terminated() { 1.0 } else { 0.0 });
        rows.extend_from_slice(&next);
    }
    rows
}

/// `spirl_sac.json`: the counters a resume continues.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Counters {
    epochs: u32,
    gradient_steps: u64,
}

/// Sums over an epoch's gradient steps of one level.
#[derive(Debug, Default)]
pub struct StepSums {
    pub steps: u64,
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub kl: f64,
    pub q: f64,
}

impl StepSums {
    /// The epoch's means under `<prefix>/…`.
    pub fn scalars(&self, prefix: &str, out: &mut BTreeMap<String, f64>) {
        let per_step = |sum: f64| if self.steps == 0 { 0.0 } else { sum / self.steps as f64 };
        out.insert(format!("{prefix}/critic_loss"), per_step(self.critic_loss));
        out.insert(format!("{prefix}/actor_loss"), per_step(self.actor_loss));
        out.insert(format!("{prefix}/prior_kl"), per_step(self.kl));
        out.insert(format!("{prefix}/q_mean"), per_step(self.q));
    }
}

/// SPiRL's high level: SAC over z, held towards the frozen prior — the whole of
/// `spirl_sac`'s learning and Skill-Critic's high level.
pub struct PriorSac {
    obs_dim: usize,
    latent: usize,
    settings: SacConfig,
    /// The frozen prior p(z | s), on the plain device.
    prior: GaussianPolicy,
    actor: Option<GaussianPolicy>,
    critics: Option<TwinQ>,
    temperature: Option<Temperature>,
    targets: TwinQ,
    actor_optimizer: ModuleOptimizer,
    critic_optimizer: ModuleOptimizer,
    temperature_optimizer: ModuleOptimizer,
    device: Device,
}

fn adam() -> ModuleOptimizer {
    AdamConfig::new().init()
}

/// A temperature module starting at α = `alpha`.
pub(crate) fn temperature(alpha: f64, device: &Device) -> Temperature {
    Temperature { log_alpha: Param::from_tensor(Tensor::<1>::from_floats([alpha.ln() as f32], device)) }
}

/// α of a temperature module.
pub(crate) fn alpha_of(temperature: &Temperature) -> f64 {
    f64::from(to_vec(temperature.log_alpha.val())[0]).exp()
}

impl PriorSac {
    /// π starting as `prior` (on the training device), critics `settings.hidden` wide over
    /// (s, z), α at `settings.init_alpha`, δ = `target_divergence`.
    pub fn new(
        prior: &GaussianPolicy,
        obs_dim: usize,
        latent: usize,
        settings: &SacConfig,
        target_divergence: f64,
        device: &Device,
    ) -> Self {
        let critics = TwinQ::new(obs_dim, latent, settings.hidden as usize, device);
        nets::materialize(&critics);
        Self {
            obs_dim,
            latent,
            settings: SacConfig { target_divergence, ..settings.clone() },
            prior: prior.valid(),
            targets: critics.valid(),
            actor: Some(prior.clone()),
            critics: Some(critics),
            temperature: Some(temperature(settings.init_alpha, device)),
            actor_optimizer: adam(),
            critic_optimizer: adam(),
            temperature_optimizer: adam(),
            device: device.clone(),
        }
    }

    pub fn actor(&self) -> &GaussianPolicy {
        self.actor.as_ref().expect("the actor should be present between updates")
    }

    pub fn alpha(&self) -> f64 {
        alpha_of(self.temperature.as_ref().expect("the temperature should be present between updates"))
    }

    /// KL(π(· | s) ‖ p(· | s)) per row of `obs`, with π's mean `mean` (the prior's side
    /// carries no gradient).
    fn divergence(&self, mean: Tensor<2>, log_std: Tensor<1>, obs: Tensor<2>) -> Tensor<1> {
        let prior_mean = self.prior.mean.forward(obs.inner());
        gaussian_kl_tensor(mean, log_std, prior_mean, self.prior.log_std.val())
    }

    /// min(Q̄₁, Q̄₂)(s′, z′), z′ = μ(s′) + σ ε for `noise` ε, on the plain device: the value
    /// of choosing anew at `next_obs` (Skill-Critic's low-level target at a skill's end).
    pub fn target_value(&self, next_obs: Tensor<2>, noise: Tensor<2>) -> Tensor<1> {
        let plain = self.actor().valid();
        let [b, _] = next_obs.dims();
        let z = plain.mean.forward(next_obs.clone()) + plain.log_std.val().unsqueeze::<2>().expand([b, self.latent]).exp() * noise;
        let (q1, q2) = self.targets.forward(next_obs, z);
        q1.min_pair(q2)
    }

    /// One gradient step on `batch` (rows s | z | R | done | s′), adding to `sums`.
    pub fn step(&mut self, batch: &Sample, rng: &mut Rng, sums: &mut StepSums) {
        let (b, od, l) = (batch.rewards.len(), self.obs_dim, self.latent);
        let lr = self.settings.learning_rate;
        let inner = self.device.clone().inner();
        let noise = |rng: &mut Rng, device: &Device| tensor2((0..b * l).map(|_| rng.normal() as f32).collect(), b, l, device);
        let obs = tensor2(batch.obs.clone(), b, od, &self.device);

        // 1. The temperature, towards the target divergence.
        let actor = self.actor.take().expect("the actor should be present between updates");
        let mean = actor.mean.forward(obs.clone());
        let kl = self.divergence(mean.clone(), actor.log_std.val(), obs.clone());
        let kls = to_vec(kl.clone().detach());
        let temperature = self.temperature.take().expect("the temperature should be present between updates");
        let slope = temperature_gradient(&kls, alpha_of(&temperature), self.settings.target_divergence);
        let temperature = if self.settings.autotune {
            let loss = temperature.log_alpha.val().sum() * slope;
            let grads = GradientsParams::from_grads(loss.backward(), &temperature);
            self.temperature_optimizer.step(lr, temperature, grads)
        } else {
            temperature
        };
        let alpha = alpha_of(&temperature);
        self.temperature = Some(temperature);

        // 2. The policy, through the critics, held near the prior.
        let critics = self.critics.take().expect("the critics should be present between updates");
        let log_std = actor.log_std.val();
        let z = mean + log_std.unsqueeze::<2>().expand([b, l]).exp() * noise(rng, &self.device);
        let (q1, q2) = critics.forward(obs.clone(), z);
        let loss = (kl * alpha - q1.min_pair(q2)).mean();
        sums.actor_loss += f64::from(to_vec(loss.clone().detach())[0]);
        sums.kl += kls.iter().map(|&k| f64::from(k)).sum::<f64>() / b as f64;
        let grads = GradientsParams::from_grads(loss.backward(), &actor);
        self.actor = Some(self.actor_optimizer.step(lr, actor, grads));

        // 3. The critics, towards the divergence-regularised target.
        let next_obs = tensor2(batch.next_obs.clone(), b, od, &inner);
        let plain = self.actor().valid();
        let next_mean = plain.mean.forward(next_obs.clone());
        let next_log_std = plain.log_std.val();
        let next_kl = self.divergence(next_mean.clone(), next_log_std.clone(), next_obs.clone());
        let next_z = next_mean + next_log_std.unsqueeze::<2>().expand([b, l]).exp() * noise(rng, &inner);
        let (q1_next, q2_next) = self.targets.forward(next_obs, next_z);
        let rewards = Tensor::<1>::from_floats(batch.rewards.as_slice(), &inner);
        let dones = Tensor::<1>::from_floats(batch.dones.as_slice(), &inner);
        let target = Tensor::from_inner(critic_target(rewards, dones, q1_next, q2_next, next_kl, alpha, self.settings.gamma));
        let zs = tensor2(batch.actions.clone(), b, l, &self.device);
        let (q1, q2) = critics.forward(obs, zs);
        sums.q += f64::from(to_vec(q1.clone().detach().mean())[0]);
        let loss = super::sac::critic_loss(q1, q2, target) * 0.5;
        sums.critic_loss += f64::from(to_vec(loss.clone().detach())[0]);
        let grads = GradientsParams::from_grads(loss.backward(), &critics);
        let critics = self.critic_optimizer.step(lr, critics, grads);

        // 4. The targets.
        let targets = std::mem::replace(&mut self.targets, TwinQ { q1: critics.q1.valid(), q2: critics.q2.valid() });
        self.targets = polyak(targets, &critics, self.settings.tau);
        self.critics = Some(critics);
        sums.steps += 1;
    }

    /// Its checkpoint records, named `<prefix>_actor.bpk` and so on.
    pub fn records(&self, prefix: &str) -> Result<Vec<Record>, NetError> {
        let critics = self.critics.as_ref().expect("the critics should be present between updates");
        let temperature = self.temperature.as_ref().expect("the temperature should be present between updates");
        Ok(vec![
            (format!("{prefix}_actor.bpk"), nets::to_bytes(self.actor())?),
            (format!("{prefix}_critics.bpk"), nets::to_bytes(critics)?),
            (format!("{prefix}_targets.bpk"), nets::to_bytes(&self.targets)?),
            (format!("{prefix}_temperature.bpk"), nets::to_bytes(temperature)?),
            (format!("{prefix}_actor_optimizer.bpk"), optimizer_bytes(&self.actor_optimizer)?),
            (format!("{prefix}_critic_optimizer.bpk"), optimizer_bytes(&self.critic_optimizer)?),
            (format!("{prefix}_temperature_optimizer.bpk"), optimizer_bytes(&self.temperature_optimizer)?),
        ])
    }

    /// Restores what [`PriorSac::records`] wrote under `prefix`.
    pub fn restore(&mut self, dir: &Path, prefix: &str) -> Result<(), AlgoError> {
        let actor = load_record(self.actor.clone().expect("the actor should be present"), dir, &format!("{prefix}_actor"))?;
        let critics = load_record(self.critics.clone().expect("the critics should be present"), dir, &format!("{prefix}_critics"))?;
        let temperature =
            load_record(self.temperature.clone().expect("the temperature should be present"), dir, &format!("{prefix}_temperature"))?;
        let targets = load_record(critics.valid(), dir, &format!("{prefix}_targets"))?;
        let read = |name: &str| crate::checkpoint::read_optimizer(dir, &format!("{prefix}_{name}"), adam());
        (self.actor_optimizer, self.critic_optimizer, self.temperature_optimizer) =
            (read("actor_optimizer")?, read("critic_optimizer")?, read("temperature_optimizer")?);
        (self.actor, self.critics, self.temperature, self.targets) = (Some(actor), Some(critics), Some(temperature), targets);
        Ok(())
    }
}

/// The skills a skill-based SAC acts with: the file's decoder, prior and statistics, checked
/// against the run (dimensions, horizon, resolutions).
pub(crate) fn load_skills(config: &RunConfig, device: &Device) -> Result<skills::LoadedSkills, AlgoError> {
    let file = SkillsFile::read(&config.skills).map_err(SkillsError::File)?;
    let (task, m) = (config.task_info(), &file.meta);
    if m.obs_dim != task.obs_dim || m.act_dim != task.act_dim {
        let reason =
            format!("made for obs {} act {}, task {} has obs {} act {}", m.obs_dim, m.act_dim, task.name, task.obs_dim, task.act_dim);
        return Err(SkillsError::File(reason).into());
    }
    if m.horizon != config.segment_steps as usize {
        return Err(AlgoError::Config(format!("segment_steps = {}: must equal the skill horizon H = {}", config.segment_steps, m.horizon)));
    }
    m.serves(config.algo).map_err(SkillsError::File)?;
    Ok(skills::load(&file, device)?)
}

/// The gradient steps an epoch of `new` transitions takes: round(`updates_per_step` × new)
/// once the buffer holds `learning_starts`, else none.
pub(crate) fn gradient_steps(settings: &SacConfig, buffer: &ReplayBuffer, new: usize) -> u64 {
    if (buffer.len() as u64) < settings.learning_starts.max(1) { 0 } else { (new as f64 * settings.updates_per_step).round() as u64 }
}

pub struct SpirlSac {
    config: SacConfig,
    obs_dim: usize,
    latent: usize,
    skill_hidden: usize,
    normaliser: ObsNormaliser,
    /// The fixed decoder, shipped to the actors.
    decoder: Mlp,
    high: PriorSac,
    buffer: ReplayBuffer,
    counters: Counters,
}

impl SpirlSac {
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, AlgoError> {
        let loaded = load_skills(config, device)?;
        let (od, latent) = (loaded.meta.obs_dim, loaded.meta.latent_dim);
        Ok(Self {
            config: config.sac.clone(),
            obs_dim: od,
            latent,
            skill_hidden: loaded.meta.hidden,
            normaliser: loaded.normaliser.clone(),
            decoder: loaded.decoder().valid(),
            high: PriorSac::new(loaded.prior(), od, latent, &config.sac, config.sac.target_divergence, device),
            buffer: ReplayBuffer::new(od, latent, config.sac.buffer_size as usize),
            counters: Counters::default(),
        })
    }

    /// The task's action width (the decoder's output).
    fn decoder_act(&self) -> usize {
        self.decoder.out.weight.val().dims()[1]
    }
}

impl Algorithm for SpirlSac {
    fn aux_dim(&self) -> usize {
        Aux { latent: self.latent, act: self.decoder_act() }.dim()
    }

    fn sections(&self, _total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        let spec = HierSpec {
            latent: self.latent,
            skill_hidden: self.skill_hidden,
            low_hidden: self.skill_hidden,
            low: LowMode::Fixed,
            mix: Mix::Fixed { alpha: 0.0 },
            horizons: Vec::new(),
        };
        Ok(vec![
            ("hier".into(), serde_json::to_vec(&spec).expect("the hier spec should serialise")),
            ("high".into(), nets::to_bytes(self.high.actor())?),
            ("decoder".into(), nets::to_bytes(&self.decoder)?),
            ("obs_norm".into(), self.normaliser.to_bytes()),
        ])
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let (groups, ends) = trajectory::group(segments);
        let episodes = tracker.add_groups(&groups, &ends);
        let aux = Aux { latent: self.latent, act: self.decoder_act() };
        let rows = transitions(&groups, aux, self.obs_dim, &self.normaliser);
        let new = rows.len() / self.buffer.width();
        self.counters.epochs += 1;
        self.buffer.push_epoch(self.counters.epochs, rows);
        let mut sums = StepSums::default();
        for _ in 0..gradient_steps(&self.config, &self.buffer, new) {
            let batch = self.buffer.sample(self.config.batch_size as usize, rng);
            self.high.step(&batch, rng, &mut sums);
        }
        self.counters.gradient_steps += sums.steps;
        let mut scalars = BTreeMap::new();
        sums.scalars("high", &mut scalars);
        scalars.insert("sac/alpha".into(), self.high.alpha());
        scalars.insert("sac/gradient_steps".into(), sums.steps as f64);
        scalars.insert("sac/buffer_transitions".into(), self.buffer.len() as f64);
        EpochUpdate { scalars, episodes, histograms: BTreeMap::new() }
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let mut records = self.high.records("spirl")?;
        records.push(("spirl_sac.json".into(), serde_json::to_vec_pretty(&self.counters).expect("the counters should serialise")));
        records.push((replay::RECORD_FILE.into(), self.buffer.records().0));
        Ok(records)
    }

    fn shared_records(&self) -> Vec<SharedFile> {
        self.buffer.records().1
    }

    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let counters: Counters = read_json(dir, "spirl_sac.json")?;
        let buffer = self.buffer.restore(dir)?;
        self.high.restore(dir, "spirl")?;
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
    fn the_prior_regularised_target_and_temperature_match_the_reference() {
        let (r, d, q1n, q2n, kl) = ([2.0f32, 1.0, 0.0], [0.0f32, 0.0, 1.0], [1.0f32, -2.0, 5.0], [0.5f32, -1.0, 6.0], [0.3f32, 4.0, 1.0]);
        let (alpha, gamma) = (0.5, 0.99);
        let got = to_vec(critic_target(t1(&r), t1(&d), t1(&q1n), t1(&q2n), t1(&kl), alpha, gamma));
        for i in 0..3 {
            let want = f64::from(r[i]) + gamma * (1.0 - f64::from(d[i])) * (f64::from(q1n[i].min(q2n[i])) - alpha * f64::from(kl[i]));
            assert!((f64::from(got[i]) - want).abs() < 1e-5, "row {i}: {got:?} vs {want}");
        }
        // Within δ of the prior α falls (a positive gradient of log α), beyond it rises.
        assert!((temperature_gradient(&[1.0, 3.0], 0.5, 5.0) - 1.5).abs() < 1e-12);
        assert!((temperature_gradient(&[8.0, 6.0], 2.0, 5.0) + 4.0).abs() < 1e-12);
    }
}
