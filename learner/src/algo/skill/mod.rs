//! The skill-based algorithms (docs/algorithms.md, DSR and the table): DSR and its ablations and baselines,
//! on the actor/learner runtime.
//!
//! One rollout segment is one skill execution: the actor samples z ~ π_h(· | s) at the
//! first step of every segment and the run's `segment_steps` equals the skill horizon H,
//! so a segment shorter than H is a skill cut by the episode's end or by the epoch's (a
//! truncation of the TA-MDP transition, bootstrapped with V_h). Per step the actor
//! records, besides (s, recorded action, its log-prob, r), the auxiliary floats of
//! [`Aux`]: z, the decoder's action a_dec, the weight α, log π_h(z | s_0), the RND error.
//!
//! | algo | low level | α |
//! |---|---|---|
//! | `dsr` | residual PPO on â, a = a_dec + α â | S(RND error) |
//! | `reskill` | residual PPO | ReSkill's schedule of the per-worker step (global / `reskill_workers`) |
//! | `direct_refinement` | PPO on N(tanh(decoder(s, z)), σ²) itself | — |
//! | `no_refinement` | fixed decoder | 0 |
//! | `spirl` | fixed decoder; π_h penalised by KL to the prior | 0 |
//! | `multires` | fixed decoders of several horizons, π_h chooses one per decision | 0 |
//! | `multires_dsr` | as `multires`, with DSR's residual PPO on whichever decoder runs | S(RND error) |
//!
//! The multi-resolution algos (docs/algorithms.md, multi-resolution skills) take a skills file of several horizons
//! (`praxis pretrain --horizons`). π_h is then [`MultiHigh`]: a choice c over the
//! resolutions and a Gaussian head per resolution, each head initialised from its
//! resolution's prior. Its action is the skill code z ⊕ one-hot(c) (which the residual and
//! RND also read in place of z). A segment is one chosen skill of its own horizon H_c,
//! `segment_steps` the longest; the TA-MDP transition of d steps is discounted by
//! γ̃^(d / H_ref) ([`math::ta_discounts`], H_ref = `dsr.reference_horizon`), and the
//! residual's env steps by γ̃^(1 / H_ref).

//!
//! Checkpoint records: `high.bpk`, `low.bpk` (residual and direct), `rnd_target.bpk` and
//! `rnd_predictor.bpk` (dsr), the three optimizers' `*_optimizer.bpk`, and `skill.json`
//! (epochs updated, SPiRL's adapted coefficient).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, Param};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, SkillObjective};
use praxis_proto::frame::Segment;
use praxis_proto::registry::{SkillVariant, Weight};
use praxis_proto::skills::SkillsFile;
use praxis_proto::weights::f32s_to_bytes;
use serde::{Deserialize, Serialize};

use super::{Algorithm, EpochUpdate, Record, load_record, optimizer_bytes, read_json};
use crate::error::{AlgoError, SkillsError};
use crate::math;
use crate::nets::{self, ActorCritic, DecoderActorCritic, GaussianPolicy, Mlp, NetError, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::ppo::{self, Batch, LossTerm, Shard};
use crate::rng::Rng;
use crate::skills::{self, LoadedSkills};
use crate::trajectory::{self, EpisodeTracker, SegmentGroup};

pub use praxis_policy::hier::{HierActor, HierSpec, HierStep, LowMode, Mix, RND_HIDDEN, RND_OUT, concat_rows, rnd_errors};
pub use praxis_proto::frame::Aux;

/// The skill variant of `algo` (its registry row): how its low level acts, what weighs
/// the residual in, and whether π_h is penalised towards the prior.
pub fn variant(algo: Algo) -> SkillVariant {
    algo.info().skill.unwrap_or(SkillVariant { low: LowMode::Fixed, weight: Weight::Zero, prior_penalty: false })
}

/// SPiRL's regularisation of π_h, the skill variant's prior penalty: the high-level loss
/// gains `coef · mean KL(π(·|s) ‖ prior(·|s))`.
struct PriorPenalty<'a> {
    prior: &'a GaussianPolicy,
    coef: f64,
}

impl LossTerm for PriorPenalty<'_> {
    fn name(&self) -> &'static str {
        "prior_kl"
    }

    fn shard(&self, shard: &Shard<'_>) -> Option<(Tensor<1>, f64, f64)> {
        let (mean, log_std) = shard.gaussian.clone().expect("a prior penalty needs a Gaussian policy");
        let prior_mean = self.prior.mean.forward(shard.obs.clone()).detach();
        let kl = nets::gaussian_kl_tensor(mean, log_std, prior_mean, self.prior.log_std.val().detach()).sum() * shard.scale;
        let value = f64::from(kl.clone().detach().into_scalar::<f32>());
        Some((kl, self.coef, value))
    }
}

/// Adam of the two PPO levels (CleanRL's ε = 1e-5).
fn ppo_optimizer() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-5).init()
}

/// Adam of the RND predictor (burn's defaults).
fn rnd_optimizer() -> ModuleOptimizer {
    AdamConfig::new().init()
}

/// The skill learner's own checkpoint state (`skill.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct SkillState {
    /// Epochs updated (the critic warm-up counts them).
    epochs_done: u32,
    /// SPiRL's adapted KL coefficient.
    spirl_coef: f64,
}

mod batch;
mod multires;
mod rnd;
#[cfg(test)]
pub(crate) mod tests;

pub use multires::MultiHigh;
pub use rnd::RND_MINIBATCH;
use rnd::{RndTraining, train_predictor};

/// The high-level learner: one Gaussian π_h, or the multi-resolution one.
#[derive(Clone)]
enum High {
    Single(ActorCritic),
    Multi(MultiHigh),
}

impl High {
    /// V_h of normalised observations, without a graph.
    fn values(&self, x: Tensor<2>) -> Vec<f32> {
        match self {
            High::Single(high) => to_vec(high.valid().value(x)),
            High::Multi(high) => to_vec(nets::PolicyValue::state_value(&high.valid(), x)),
        }
    }

    /// The mean log σ over every head.
    fn log_std_mean(&self) -> f64 {
        let log_std: Vec<f32> = match self {
            High::Single(high) => to_vec(high.policy.log_std.val()),
            High::Multi(high) => high.heads.iter().flat_map(|h| to_vec(h.log_std.val())).collect(),
        };
        log_std.iter().map(|&v| f64::from(v)).sum::<f64>() / log_std.len() as f64
    }
}

/// The low-level learner of an algo.
enum Low {
    Residual(ActorCritic),
    Direct(DecoderActorCritic),
    None,
}

/// The learner's side of a skill-based run.
pub struct SkillLearner {
    pub algo: Algo,
    config: RunConfig,
    aux: Aux,
    obs_dim: usize,
    skills: LoadedSkills,
    /// The frozen decoders, one per resolution, on the autodiff device's inner device (for
    /// bootstrap a_dec and the weights of the fixed and residual algos).
    decoders: Vec<Mlp>,
    /// The skills' horizons with several resolutions; empty with one.
    horizons: Vec<usize>,
    /// The prior on the training device (SPiRL's penalty target).
    prior: GaussianPolicy,
    high: Option<High>,
    high_optimizer: ModuleOptimizer,
    low: Low,
    low_optimizer: ModuleOptimizer,
    rnd_target: Mlp,
    rnd_predictor: Option<Mlp>,
    rnd_optimizer: ModuleOptimizer,
    spirl_coef: f64,
    /// Epochs updated so far (for the critic warm-up).
    epochs_done: u32,
    device: Device,
}

/// Everything an epoch's update reports.
pub struct HierUpdate {
    pub scalars: BTreeMap<String, f64>,
    /// Per-step α and RND error of the epoch's data (TensorBoard histograms).
    pub histograms: BTreeMap<String, Vec<f64>>,
}

impl SkillLearner {
    /// Loads the skills of the run and builds every network.
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, AlgoError> {
        let algo = config.algo;
        if algo.family() != praxis_proto::config::Family::Skill {
            return Err(AlgoError::Config(format!("algo {algo} is not skill-based")));
        }
        let file = SkillsFile::read(&config.skills).map_err(SkillsError::File)?;
        let task = config.task_info();
        let m = &file.meta;
        if m.obs_dim != task.obs_dim || m.act_dim != task.act_dim {
            return Err(SkillsError::File(format!(
                "made for obs {} act {}, task {} has obs {} act {}",
                m.obs_dim, m.act_dim, task.name, task.obs_dim, task.act_dim
            ))
            .into());
        }
        if m.horizon != config.segment_steps as usize {
            return Err(AlgoError::Config(format!(
                "segment_steps = {}: must equal the skill horizon H = {}",
                config.segment_steps, m.horizon
            )));
        }
        m.serves(algo).map_err(SkillsError::File)?;
        let inner = device.clone().inner();
        let skills = skills::load(&file, device)?;
        let decoders: Vec<Mlp> = skills.decoders.iter().map(|d| d.valid()).collect();
        let horizons = m.horizons.clone();
        // l is the width of the skill code the levels below π_h read: z, or z ⊕ one-hot(c).
        let (od, ad, l) = (m.obs_dim, m.act_dim, m.latent_dim + horizons.len());
        let hidden = config.ppo.hidden as usize;
        let high = if horizons.is_empty() {
            High::Single(ActorCritic { policy: skills.prior().clone(), value: Mlp::new(od, hidden, 1, 1.0, device) })
        } else {
            High::Multi(MultiHigh {
                heads: skills.priors.clone(),
                choice: Mlp::new(od, m.hidden, horizons.len(), 0.01, device),
                value: Mlp::new(od, hidden, 1, 1.0, device),
            })
        };
        let low = match variant(algo).low {
            LowMode::Residual => {
                let policy = GaussianPolicy::with_log_std(od + l + ad, ad, hidden, config.dsr.low_init_log_std, device);
                Low::Residual(ActorCritic { policy, value: Mlp::new(od + l + ad, hidden, 1, 1.0, device) })
            }
            LowMode::Direct => Low::Direct(DecoderActorCritic {
                decoder: skills.decoder().clone(),
                log_std: Param::from_tensor(Tensor::<1>::ones([ad], device) * config.dsr.low_init_log_std),
                value: Mlp::new(od + l, hidden, 1, 1.0, device),
            }),
            LowMode::Fixed => Low::None,
        };
        let rnd_target = Mlp::new(od + l, RND_HIDDEN, RND_OUT, 1.0, &inner);
        let rnd_predictor = (variant(algo).weight == Weight::Novelty).then(|| Mlp::new(od + l, RND_HIDDEN, RND_OUT, 1.0, device));
        let prior = skills.prior().clone();
        // Every weight drawn now, in one order: the updates may first touch them on
        // several threads at once.
        match &high {
            High::Single(high) => nets::materialize(high),
            High::Multi(high) => nets::materialize(high),
        }
        match &low {
            Low::Residual(low) => nets::materialize(low),
            Low::Direct(low) => nets::materialize(low),
            Low::None => {}
        }
        nets::materialize(&rnd_target);
        if let Some(predictor) = &rnd_predictor {
            nets::materialize(predictor);
        }
        Ok(Self {
            algo,
            aux: Aux { latent: l, act: ad },
            obs_dim: od,
            decoders,
            horizons,
            prior,
            high: Some(high),
            high_optimizer: ppo_optimizer(),
            low,
            low_optimizer: ppo_optimizer(),
            rnd_target,
            rnd_predictor,
            rnd_optimizer: rnd_optimizer(),
            spirl_coef: config.dsr.spirl_kl_coef,
            epochs_done: 0,
            device: device.clone(),
            config: config.clone(),
            skills,
        })
    }

    pub fn aux(&self) -> Aux {
        self.aux
    }

    /// The frozen observation statistics of the skills (shipped as `obs_norm`).
    pub fn normaliser(&self) -> &ObsNormaliser {
        &self.skills.normaliser
    }

    /// α mixing of the version about to be published, at `total_env_steps`.
    pub fn mix(&self, total_env_steps: u64) -> Mix {
        let d = &self.config.dsr;
        match variant(self.algo).weight {
            Weight::Novelty => Mix::Rnd { alpha_max: d.alpha_max, k: d.rnd_k, c: d.rnd_c },
            Weight::Schedule => {
                let clock = total_env_steps as f64 / f64::from(d.reskill_workers.max(1));
                Mix::Fixed { alpha: math::reskill_weight(clock, d.reskill_k, d.reskill_c) }
            }
            Weight::Zero => Mix::Fixed { alpha: 0.0 },
        }
    }

    /// The sections of the weight blob of the next version (see [`Algorithm::sections`]).
    fn blob_sections(&self, total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        let high = self.high.as_ref().expect("the high-level model should be present between updates");
        let spec = HierSpec {
            latent: self.skills.meta.latent_dim,
            skill_hidden: self.skills.meta.hidden,
            low_hidden: self.config.ppo.hidden as usize,
            low: variant(self.algo).low,
            mix: self.mix(total_env_steps),
            horizons: self.horizons.clone(),
        };
        let mut out = vec![("hier".to_string(), serde_json::to_vec(&spec).expect("the hier spec should serialise"))];
        match high {
            High::Single(high) => out.push(("high".into(), nets::to_bytes(&high.policy)?)),
            High::Multi(high) => {
                out.push(("choice".into(), nets::to_bytes(&high.choice)?));
                for (l, head) in high.heads.iter().enumerate() {
                    out.push((spec.sections_of(l).0, nets::to_bytes(head)?));
                }
            }
        }
        let decoders = |out: &mut Vec<(String, Vec<u8>)>| -> Result<(), NetError> {
            for (l, decoder) in self.decoders.iter().enumerate() {
                out.push((spec.sections_of(l).1, nets::to_bytes(decoder)?));
            }
            Ok(())
        };
        match &self.low {
            Low::Residual(low) => {
                decoders(&mut out)?;
                out.push(("low".into(), nets::to_bytes(&low.policy)?));
            }
            Low::Direct(low) => {
                out.push(("decoder".into(), nets::to_bytes(&low.decoder)?));
                out.push(("low_log_std".into(), f32s_to_bytes(&to_vec(low.log_std.val()))));
            }
            Low::None => decoders(&mut out)?,
        }
        if let Some(predictor) = &self.rnd_predictor {
            out.push(("rnd_target".into(), nets::to_bytes(&self.rnd_target)?));
            out.push(("rnd_predictor".into(), nets::to_bytes(predictor)?));
        }
        out.push(("obs_norm".into(), self.skills.normaliser.to_bytes()));
        Ok(out)
    }

    fn normalised(&self, raw: &[f32]) -> Vec<f32> {
        let mut obs = raw.to_vec();
        self.skills.normaliser.apply(&mut obs);
        obs
    }

    fn inner(&self) -> Device {
        self.device.clone().inner()
    }

    /// V_h of normalised observations `[n, obs]`, without a graph.
    fn high_values(&self, obs: &[f32]) -> Vec<f32> {
        let n = obs.len() / self.obs_dim;
        if n == 0 {
            return Vec::new();
        }
        self.high.as_ref().expect("high-level model").values(tensor2(obs.to_vec(), n, self.obs_dim, &self.inner()))
    }

    /// V_l of low-level inputs `[n, width]`, without a graph.
    fn low_values(&self, x: &[f32], width: usize) -> Vec<f32> {
        let n = x.len() / width;
        if n == 0 {
            return Vec::new();
        }
        let x = tensor2(x.to_vec(), n, width, &self.inner());
        match &self.low {
            Low::Residual(low) => to_vec(low.valid().value(x)),
            Low::Direct(low) => to_vec(low.valid().value.forward(x).squeeze_dim::<1>(1)),
            Low::None => vec![0.0; n],
        }
    }

    /// The low level's input per step: concat(s, z, a_dec) for a residual, concat(s, z) for direct.
    fn low_input(&self, obs: &[f32], z: &[f32], a_dec: &[f32], rows: usize) -> (Vec<f32>, usize) {
        let (od, l, ad) = (self.obs_dim, self.aux.latent, self.aux.act);
        match self.low {
            Low::Direct(_) => (concat_rows(&[(obs, od), (z, l)], rows), od + l),
            _ => (concat_rows(&[(obs, od), (z, l), (a_dec, ad)], rows), od + l + ad),
        }
    }

    /// Builds the TA-MDP batch and the low-level batch of the epoch's groups, runs the
    /// updates (high-level PPO, low-level PPO, RND) and returns the epoch's scalars.
    ///
    /// The three updates are independent given the epoch's batches (each learns from the
    /// frozen version's data alone), so with two or more threads they run at once: the
    /// high level then RND on one thread, the low level on the others (its data-parallel
    /// minibatches). Each draws from a stream of its own, split off the learner's in a fixed
    /// order whatever the thread count, so the result does not depend on the threads'
    /// timing, and one and two threads give the same bits.
    pub fn update_groups(&mut self, groups: &[SegmentGroup], rng: &mut Rng) -> HierUpdate {
        let started = std::time::Instant::now();
        let mut built = self.build(groups);
        let mut scalars = std::mem::take(&mut built.scalars);
        scalars.insert("time/build_s".into(), started.elapsed().as_secs_f64());

        let (mut high_rng, mut low_rng, mut rnd_rng) = (Rng::new(rng.next_u64()), Rng::new(rng.next_u64()), Rng::new(rng.next_u64()));
        let threads = self.config.update_threads();
        // The side thread's share; the low level, the largest update, gets the rest.
        let side_threads = (threads / 3).max(1);
        let low_threads = threads.saturating_sub(side_threads).max(1);
        let (config, device, algo) = (&self.config, &self.device, self.algo);
        let mut prior = variant(algo).prior_penalty.then_some(PriorPenalty { prior: &self.prior, coef: self.spirl_coef });
        // Critic warm-up: the prior-initialised π_h is already a policy; its first updates
        // would follow the advantages of an untrained V_h.
        let warmup = self.epochs_done < config.dsr.critic_warmup_epochs;
        let policy_coef = if warmup { 0.0 } else { 1.0 };
        let high = self.high.take().expect("high-level model");
        let low = std::mem::replace(&mut self.low, Low::None);
        let predictor = self.rnd_predictor.take();
        let (high_optimizer, low_optimizer, rnd_optimizer) = (&mut self.high_optimizer, &mut self.low_optimizer, &mut self.rnd_optimizer);
        let rnd_target = &self.rnd_target;
        let rnd_width = self.obs_dim + self.aux.latent;
        let built_ref = &built;

        let side = move || {
            let started = std::time::Instant::now();
            let high_config = praxis_proto::config::PpoConfig { target_kl: config.dsr.high_target_kl, ..config.ppo.clone() };
            let extra = prior.as_mut().map(|p| p as &mut dyn LossTerm);
            let options = ppo::Options { minibatches: config.dsr.high_minibatches, policy_coef, extra, threads: side_threads };
            let (high, stats) = match high {
                High::Single(high) => {
                    let (high, stats) =
                        ppo::update_with(high, high_optimizer, &built_ref.high, &high_config, options, &mut high_rng, device);
                    (High::Single(high), stats)
                }
                High::Multi(high) => {
                    let (high, stats) =
                        ppo::update_with(high, high_optimizer, &built_ref.high, &high_config, options, &mut high_rng, device);
                    (High::Multi(high), stats)
                }
            };
            let high_s = started.elapsed().as_secs_f64();
            let started = std::time::Instant::now();
            let rnd = predictor.map(|predictor| {
                let training =
                    RndTraining { inputs: &built_ref.rnd_inputs, width: rnd_width, dsr: &config.dsr, threads: side_threads, device };
                let (predictor, after) = train_predictor(predictor, rnd_target, rnd_optimizer, &training, &mut rnd_rng);
                (predictor, after, started.elapsed().as_secs_f64())
            });
            (high, stats, high_s, rnd)
        };
        let low_update = move || {
            let started = std::time::Instant::now();
            let options = ppo::Options::of(&config.ppo, low_threads);
            let (low, stats) = match low {
                Low::Residual(low) => {
                    let (low, stats) = ppo::update_with(low, low_optimizer, &built_ref.low, &config.ppo, options, &mut low_rng, device);
                    (Low::Residual(low), Some(stats))
                }
                Low::Direct(low) => {
                    let (low, stats) = ppo::update_with(low, low_optimizer, &built_ref.low, &config.ppo, options, &mut low_rng, device);
                    (Low::Direct(low), Some(stats))
                }
                Low::None => (Low::None, None),
            };
            (low, stats, started.elapsed().as_secs_f64())
        };
        let ((high, high_stats, high_s, rnd), (low, low_stats, low_s)) = if threads >= 2 {
            std::thread::scope(|scope| {
                let side = scope.spawn(side);
                let low = low_update();
                (side.join().expect("the high-level and RND update thread panicked"), low)
            })
        } else {
            (side(), low_update())
        };

        self.epochs_done += 1;
        self.high = Some(high);
        self.low = low;
        high_stats.scalars_as("high", &mut scalars);
        scalars.insert("time/high_update_s".into(), high_s);
        scalars.insert("samples/high".into(), built.high.len() as f64);
        if variant(self.algo).prior_penalty {
            // PPO's adaptive KL coefficient, aimed at the target divergence. Not during the
            // critic warm-up: π_h is not trained then, so it stays the prior and its KL ≈ 0,
            // which would halve the coefficient every warm-up epoch before learning starts.
            let target = self.config.dsr.spirl_target_kl;
            if !warmup && high_stats.extra_value() > 1.5 * target {
                self.spirl_coef = (self.spirl_coef * 2.0).min(100.0);
            } else if !warmup && high_stats.extra_value() < target / 1.5 {
                self.spirl_coef = (self.spirl_coef / 2.0).max(1e-4);
            }
            scalars.insert("high/prior_kl_coef".into(), self.spirl_coef);
        }
        if let Some(stats) = low_stats {
            stats.scalars_as("low", &mut scalars);
            scalars.insert("time/low_update_s".into(), low_s);
            scalars.insert("samples/low".into(), built.low.len() as f64);
        }
        if let Some((predictor, after, rnd_s)) = rnd {
            self.rnd_predictor = Some(predictor);
            scalars.insert("rnd/error_after".into(), after);
            scalars.insert("time/rnd_update_s".into(), rnd_s);
            scalars.insert("samples/rnd".into(), (built.rnd_inputs.len() / rnd_width) as f64);
        }
        scalars.insert("high/log_std_mean".into(), self.high.as_ref().expect("high-level model").log_std_mean());
        HierUpdate { scalars, histograms: std::mem::take(&mut built.histograms) }
    }

    /// Trains the predictor on normalised (s, z) rows for the configured rounds (as an epoch would).
    pub fn train_rnd(&mut self, obs: &[f32], z: &[f32], rng: &mut Rng) -> Option<f64> {
        let n = obs.len() / self.obs_dim;
        let x = concat_rows(&[(obs, self.obs_dim), (z, self.aux.latent)], n);
        let predictor = self.rnd_predictor.take()?;
        let training = RndTraining {
            inputs: &x,
            width: self.obs_dim + self.aux.latent,
            dsr: &self.config.dsr,
            threads: self.config.update_threads(),
            device: &self.device,
        };
        let (predictor, after) = train_predictor(predictor, &self.rnd_target, &mut self.rnd_optimizer, &training, rng);
        self.rnd_predictor = Some(predictor);
        Some(after)
    }
}

impl Algorithm for SkillLearner {
    fn aux_dim(&self) -> usize {
        self.aux.dim()
    }

    fn sections(&self, total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        self.blob_sections(total_env_steps)
    }

    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate {
        let (groups, ends) = trajectory::group(segments);
        let episodes = tracker.add_groups(&groups, &ends);
        let update = self.update_groups(&groups, rng);
        EpochUpdate { scalars: update.scalars, episodes, histograms: update.histograms }
    }

    fn records(&self) -> Result<Vec<Record>, NetError> {
        let high = self.high.as_ref().expect("the high-level model should be present between updates");
        let high = match high {
            High::Single(high) => nets::to_bytes(high)?,
            High::Multi(high) => nets::to_bytes(high)?,
        };
        let mut out = vec![
            ("high.bpk".to_string(), high),
            ("high_optimizer.bpk".to_string(), optimizer_bytes(&self.high_optimizer)?),
            ("low_optimizer.bpk".to_string(), optimizer_bytes(&self.low_optimizer)?),
            ("rnd_optimizer.bpk".to_string(), optimizer_bytes(&self.rnd_optimizer)?),
        ];
        match &self.low {
            Low::Residual(low) => out.push(("low.bpk".into(), nets::to_bytes(low)?)),
            Low::Direct(low) => out.push(("low.bpk".into(), nets::to_bytes(low)?)),
            Low::None => {}
        }
        if let Some(predictor) = &self.rnd_predictor {
            out.push(("rnd_target.bpk".into(), nets::to_bytes(&self.rnd_target)?));
            out.push(("rnd_predictor.bpk".into(), nets::to_bytes(predictor)?));
        }
        let state = SkillState { epochs_done: self.epochs_done, spirl_coef: self.spirl_coef };
        out.push(("skill.json".into(), serde_json::to_vec_pretty(&state).expect("the skill state should serialise")));
        Ok(out)
    }

    /// Networks, optimizers and progress; nothing changes unless every record reads.
    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError> {
        let state: SkillState = read_json(dir, "skill.json")?;
        let high = match self.high.clone().expect("high-level model") {
            High::Single(high) => High::Single(load_record(high, dir, "high")?),
            High::Multi(high) => High::Multi(load_record(high, dir, "high")?),
        };
        let low = match &self.low {
            Low::Residual(low) => Low::Residual(load_record(low.clone(), dir, "low")?),
            Low::Direct(low) => Low::Direct(load_record(low.clone(), dir, "low")?),
            Low::None => Low::None,
        };
        let rnd = match &self.rnd_predictor {
            Some(predictor) => {
                Some((load_record(predictor.clone(), dir, "rnd_predictor")?, load_record(self.rnd_target.clone(), dir, "rnd_target")?))
            }
            None => None,
        };
        let optimizer = |name: &str, fresh: ModuleOptimizer| crate::checkpoint::read_optimizer(dir, name, fresh);
        let (high_optimizer, low_optimizer, rnd_optimizer) = (
            optimizer("high_optimizer", ppo_optimizer())?,
            optimizer("low_optimizer", ppo_optimizer())?,
            optimizer("rnd_optimizer", rnd_optimizer())?,
        );
        self.high = Some(high);
        self.low = low;
        if let Some((predictor, target)) = rnd {
            self.rnd_predictor = Some(predictor);
            self.rnd_target = target;
        }
        (self.high_optimizer, self.low_optimizer, self.rnd_optimizer) = (high_optimizer, low_optimizer, rnd_optimizer);
        (self.epochs_done, self.spirl_coef) = (state.epochs_done, state.spirl_coef);
        Ok(())
    }
}

/// The algos this module serves.
pub const ALGOS: &[Algo] =
    &[Algo::Dsr, Algo::NoRefinement, Algo::DirectRefinement, Algo::Reskill, Algo::Spirl, Algo::Multires, Algo::MultiresDsr];

/// The learner of a run of one of [`ALGOS`].
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn super::Algorithm>, AlgoError> {
    Ok(Box::new(SkillLearner::new(config, device)?))
}
