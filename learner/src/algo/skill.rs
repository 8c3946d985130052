//! The skill-based algorithms (ALGORITHMS.md §2–3): DSR and its ablations and baselines,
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
//! The multi-resolution algos (ALGORITHMS.md §5) take a skills file of several horizons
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
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use praxis_proto::config::{Algo, RunConfig, SkillObjective};
use praxis_proto::frame::Segment;
use praxis_proto::skills::SkillsFile;
use praxis_proto::weights::f32s_to_bytes;
use serde::{Deserialize, Serialize};

use super::{Algorithm, EpochUpdate, Record, optimizer_bytes, read_json, read_record};
use crate::math;
use crate::nets::{self, ActorCritic, DecoderActorCritic, GaussianPolicy, Mlp, NetError, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::parallel;
use crate::ppo::{self, Batch, PriorPenalty};
use crate::rng::Rng;
use crate::skills::{self, LoadedSkills};
use crate::trajectory::{self, EpisodeTracker, SegmentGroup};

pub use praxis_policy::hier::{HierActor, HierSpec, HierStep, LowMode, Mix, RND_HIDDEN, RND_OUT, concat_rows, rnd_errors};
pub use praxis_proto::frame::Aux;

/// Minibatch of the RND predictor's passes.
pub const RND_MINIBATCH: usize = 256;

/// How an algo's low level acts: residual, direct, or the fixed decoder (every other
/// skill-based algo; the others have no low level over skills).
pub fn low_mode(algo: Algo) -> LowMode {
    match algo {
        Algo::Dsr | Algo::Reskill | Algo::MultiresDsr => LowMode::Residual,
        Algo::DirectRefinement => LowMode::Direct,
        _ => LowMode::Fixed,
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

/// π_h of a multi-resolution run (ALGORITHMS.md §5): a categorical choice π(c | s) over
/// L resolutions (logits from `choice`, its output layer scaled by 0.01 so the choice
/// starts uniform), one Gaussian head π_l(z | s) per resolution, and V_h(s).
///
/// Its action is the code z ⊕ one-hot(c), its log-density factorised, log π(c | s) +
/// Σ_l c_l log π_l(z | s): the multi-resolution paper's Eq. 4–5, so a decision's policy
/// gradient reaches the choice and the chosen head only. Its entropy is Σ_l H[π_l], every
/// head's (Eq. 5's η H[π_z^l] is not gated), and none of the choice (Eq. 4 has no entropy
/// term: "we removed the entropic loss for the choice").
#[derive(Module, Debug)]
pub struct MultiHigh {
    pub heads: Vec<GaussianPolicy>,
    pub choice: Mlp,
    pub value: Mlp,
}

impl MultiHigh {
    /// log π(c | s) `[n, L]` of observations `[n, obs]` (max-shifted log-softmax).
    pub fn choice_log_probs(&self, x: Tensor<2>) -> Tensor<2> {
        let logits = self.choice.forward(x);
        let max = logits.clone().detach().max_dim(1);
        let log_sum = (logits.clone() - max.clone()).exp().sum_dim(1).log() + max;
        logits - log_sum
    }
}

impl nets::PolicyValue for MultiHigh {
    fn policy_terms(&self, x: Tensor<2>, actions: Tensor<2>) -> nets::PolicyTerms {
        let [_, width] = actions.dims();
        let resolutions = self.heads.len();
        let latent = width - resolutions;
        let z = actions.clone().narrow(1, 0, latent);
        let one_hot = actions.narrow(1, latent, resolutions);
        let log_prob_c = (self.choice_log_probs(x.clone()) * one_hot.clone()).sum_dim(1);
        let (mut per_head, mut entropy) = (Vec::with_capacity(resolutions), None);
        for head in &self.heads {
            let (log_prob, head_entropy) = nets::gaussian_log_prob_entropy(head.mean.forward(x.clone()), head.log_std.val(), z.clone());
            per_head.push(log_prob.unsqueeze_dim::<2>(1));
            entropy = Some(match entropy {
                Some(sum) => sum + head_entropy,
                None => head_entropy,
            });
        }
        let log_prob_z = (Tensor::cat(per_head, 1) * one_hot).sum_dim(1);
        nets::PolicyTerms {
            log_prob: (log_prob_c + log_prob_z).squeeze_dim::<1>(1),
            entropy: entropy.expect("at least two resolutions"),
            gaussian: None,
        }
    }
    fn state_value(&self, x: Tensor<2>) -> Tensor<1> {
        self.value.forward(x).squeeze_dim::<1>(1)
    }
}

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
    pub fn new(config: &RunConfig, device: &Device) -> Result<Self, String> {
        let algo = config.algo;
        if algo.family() != praxis_proto::config::Family::Skill {
            return Err(format!("algo {algo} is not skill-based"));
        }
        let file = SkillsFile::read(&config.skills)?;
        let task = config.task_info();
        let m = &file.meta;
        if m.obs_dim != task.obs_dim || m.act_dim != task.act_dim {
            return Err(format!(
                "skills: made for obs {} act {}, task {} has obs {} act {}",
                m.obs_dim, m.act_dim, task.name, task.obs_dim, task.act_dim
            ));
        }
        if m.horizon != config.segment_steps as usize {
            return Err(format!("segment_steps = {}: must equal the skill horizon H = {}", config.segment_steps, m.horizon));
        }
        m.serves(algo).map_err(|e| format!("skills: {e}"))?;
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
        let low = match low_mode(algo) {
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
        let rnd_predictor = matches!(algo, Algo::Dsr | Algo::MultiresDsr).then(|| Mlp::new(od + l, RND_HIDDEN, RND_OUT, 1.0, device));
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
        match self.algo {
            Algo::Dsr | Algo::MultiresDsr => Mix::Rnd { alpha_max: d.alpha_max, k: d.rnd_k, c: d.rnd_c },
            Algo::Reskill => {
                let clock = total_env_steps as f64 / f64::from(d.reskill_workers.max(1));
                Mix::Fixed { alpha: math::reskill_weight(clock, d.reskill_k, d.reskill_c) }
            }
            _ => Mix::Fixed { alpha: 0.0 },
        }
    }

    /// The sections of the weight blob of the next version (see [`Algorithm::sections`]).
    fn blob_sections(&self, total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError> {
        let high = self.high.as_ref().expect("the high-level model should be present between updates");
        let spec = HierSpec {
            latent: self.skills.meta.latent_dim,
            skill_hidden: self.skills.meta.hidden,
            low_hidden: self.config.ppo.hidden as usize,
            low: low_mode(self.algo),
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
        let prior = (algo == Algo::Spirl).then_some(PriorPenalty { prior: &self.prior, coef: self.spirl_coef });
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
            let options = ppo::Options { minibatches: config.dsr.high_minibatches, prior, policy_coef, bc: None, threads: side_threads };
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
        if self.algo == Algo::Spirl {
            // PPO's adaptive KL coefficient, aimed at the target divergence. Not during the
            // critic warm-up: π_h is not trained then, so it stays the prior and its KL ≈ 0,
            // which would halve the coefficient every warm-up epoch before learning starts.
            let target = self.config.dsr.spirl_target_kl;
            if !warmup && high_stats.prior_kl > 1.5 * target {
                self.spirl_coef = (self.spirl_coef * 2.0).min(100.0);
            } else if !warmup && high_stats.prior_kl < target / 1.5 {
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

    /// The batches of one epoch (see [`HierLearner::update`]).
    fn build(&self, groups: &[SegmentGroup]) -> Built {
        let aux = self.aux;
        let (od, l) = (self.obs_dim, aux.latent);
        let gamma_ta = self.config.ppo.gamma as f32;
        let lambda = self.config.ppo.gae_lambda as f32;
        // The horizon γ̃ discounts: the skill horizon H, or H_ref with several resolutions.
        let multires = !self.horizons.is_empty();
        let horizon = if multires { self.config.dsr.reference_horizon } else { self.config.segment_steps } as f32;
        let gamma_step = gamma_ta.powf(1.0 / horizon);
        let resolutions = self.horizons.len();
        let latent = self.skills.meta.latent_dim;
        // Per resolution: decisions, env steps, and the skills that reached success.
        let (mut chosen, mut chosen_steps, mut chosen_success) =
            (vec![0u64; resolutions], vec![0u64; resolutions], vec![0u64; resolutions]);
        let segment_objective = self.config.dsr.skill_objective == SkillObjective::Segment;

        // Every state, normalised, and the first state of every segment, in one pass.
        let mut high_obs_raw = Vec::new();
        let mut boot_obs_raw = Vec::new();
        for group in groups {
            for segment in &group.segments {
                high_obs_raw.extend_from_slice(&segment.obs[..od]);
            }
            if let Some(obs) = group.bootstrap_obs() {
                boot_obs_raw.extend_from_slice(obs);
            }
        }
        let high_obs = self.normalised(&high_obs_raw);
        let boot_obs = self.normalised(&boot_obs_raw);
        let high_values = self.high_values(&high_obs);
        let boot_high_values = self.high_values(&boot_obs);

        let mut high = Batch { obs_dim: od, act_dim: l, ..Default::default() };
        let low_width = match self.low {
            Low::Direct(_) => od + l,
            _ => od + l + aux.act,
        };
        let mut low = Batch { obs_dim: low_width, act_dim: aux.act, ..Default::default() };
        let mut rnd_inputs = Vec::new();
        let (mut alpha_sum, mut error_sum, mut steps) = (0.0f64, 0.0f64, 0usize);
        let mut errors = Vec::new();
        let mut alphas = Vec::new();
        let mut alpha_hist = [0u64; 10];
        let (mut seg_at, mut boot_at) = (0usize, 0usize);
        let learn_low = !matches!(self.low, Low::None);

        for group in groups {
            let count = group.segments.len();
            let values = &high_values[seg_at..seg_at + count];
            let boot_high = if group.bootstrap_obs().is_some() {
                boot_at += 1;
                boot_high_values[boot_at - 1]
            } else {
                0.0
            };
            let boot_obs_row = group.bootstrap_obs().map(|_| &boot_obs[(boot_at - 1) * od..boot_at * od]);
            let rewards: Vec<&[f32]> = group.segments.iter().map(|s| s.rewards.as_slice()).collect();
            let sums = math::segment_returns(&rewards);
            let (advantages, returns) = if multires {
                let durations: Vec<usize> = group.segments.iter().map(|s| s.steps()).collect();
                let discounts = math::ta_discounts(&durations, gamma_ta, horizon);
                math::gae_discounted(&sums, &discounts, values, boot_high, lambda)
            } else {
                math::gae(&sums, values, boot_high, gamma_ta, lambda)
            };
            for (j, segment) in group.segments.iter().enumerate() {
                let first = &segment.aux[..aux.dim()];
                if multires {
                    let c = praxis_policy::hier::choice_of(aux.z(first), latent, resolutions);
                    chosen[c] += 1;
                    chosen_steps[c] += segment.steps() as u64;
                    chosen_success[c] += u64::from(segment.flags & praxis_proto::frame::SUCCESS != 0);
                }
                high.obs.extend_from_slice(&high_obs[(seg_at + j) * od..(seg_at + j + 1) * od]);
                high.actions.extend_from_slice(aux.z(first));
                high.log_probs.push(aux.log_prob_high(first));
            }
            high.advantages.extend(advantages);
            high.returns.extend(returns);
            high.values.extend_from_slice(values);
            seg_at += count;

            // Per-step data of the group, for the low level and RND.
            let group_steps = group.steps();
            let mut obs_raw = Vec::with_capacity(group_steps * od);
            let mut z = Vec::with_capacity(group_steps * l);
            let mut a_dec = Vec::with_capacity(group_steps * aux.act);
            for segment in &group.segments {
                obs_raw.extend_from_slice(&segment.obs);
                for row in segment.aux.chunks_exact(aux.dim()) {
                    z.extend_from_slice(aux.z(row));
                    a_dec.extend_from_slice(aux.a_dec(row));
                    let alpha = aux.alpha(row);
                    alpha_sum += f64::from(alpha);
                    error_sum += f64::from(aux.rnd_error(row));
                    errors.push(aux.rnd_error(row));
                    alphas.push(f64::from(alpha));
                    alpha_hist[((alpha.clamp(0.0, 1.0) * 10.0) as usize).min(9)] += 1;
                    steps += 1;
                }
            }
            let obs = self.normalised(&obs_raw);
            if self.rnd_predictor.is_some() {
                rnd_inputs.extend(concat_rows(&[(&obs, od), (&z, l)], group_steps));
            }
            if !learn_low {
                continue;
            }
            let (x, width) = self.low_input(&obs, &z, &a_dec, group_steps);
            let low_values = self.low_values(&x, width);
            if segment_objective {
                let shaped = math::segment_shaped_rewards(&rewards, boot_high, gamma_ta);
                let mut at = 0;
                for (segment, shaped) in group.segments.iter().zip(shaped) {
                    let n = segment.steps();
                    let (adv, ret) = math::gae(&shaped, &low_values[at..at + n], 0.0, 1.0, lambda);
                    low.advantages.extend(adv);
                    low.returns.extend(ret);
                    at += n;
                }
            } else {
                let boot_low = match boot_obs_row {
                    Some(row) => {
                        let last_z = &z[(group_steps - 1) * l..];
                        let decoder = &self.decoders[praxis_policy::hier::choice_of(last_z, latent, resolutions)];
                        let row_z = concat_rows(&[(row, od), (&last_z[..latent], latent)], 1);
                        let dec = to_vec(skills::decode(decoder, tensor2(row_z, 1, od + latent, &self.inner())));
                        let (xb, wb) = self.low_input(row, last_z, &dec, 1);
                        self.low_values(&xb, wb)[0]
                    }
                    None => 0.0,
                };
                let all_rewards: Vec<f32> = rewards.iter().flat_map(|r| r.iter().copied()).collect();
                let (adv, ret) = math::gae(&all_rewards, &low_values, boot_low, gamma_step, lambda);
                low.advantages.extend(adv);
                low.returns.extend(ret);
            }
            low.values.extend_from_slice(&low_values);
            low.obs.extend(x);
            for segment in &group.segments {
                low.actions.extend_from_slice(&segment.actions);
                low.log_probs.extend_from_slice(&segment.log_probs);
            }
        }
        let mut scalars = BTreeMap::new();
        if steps > 0 {
            scalars.insert("alpha/mean".into(), alpha_sum / steps as f64);
            scalars.insert("rnd/error_mean".into(), error_sum / steps as f64);
            errors.sort_by(f32::total_cmp);
            for (name, q) in [("p10", 0.1), ("p50", 0.5), ("p90", 0.9)] {
                scalars.insert(format!("rnd/error_{name}"), f64::from(errors[((errors.len() - 1) as f64 * q).round() as usize]));
            }
            for (i, count) in alpha_hist.iter().enumerate() {
                scalars.insert(format!("alpha/hist_{i}"), *count as f64 / steps as f64);
            }
        }
        scalars.insert("high/transitions".into(), high.len() as f64);
        let mut histograms = BTreeMap::new();
        if steps > 0 {
            histograms.insert("alpha".to_string(), alphas);
            if self.rnd_predictor.is_some() {
                histograms.insert("rnd/error".to_string(), errors.iter().map(|&e| f64::from(e)).collect());
            }
        }
        let decisions: u64 = chosen.iter().sum();
        let successes: u64 = chosen_success.iter().sum();
        if decisions > 0 {
            for (l, h) in self.horizons.iter().enumerate() {
                scalars.insert(format!("choice/frac_h{h}"), chosen[l] as f64 / decisions as f64);
                scalars.insert(format!("choice/steps_frac_h{h}"), chosen_steps[l] as f64 / steps as f64);
                if successes > 0 {
                    scalars.insert(format!("choice/success_frac_h{h}"), chosen_success[l] as f64 / successes as f64);
                }
            }
            scalars.insert("choice/duration_mean".into(), steps as f64 / decisions as f64);
        }
        Built { histograms, high, low, rnd_inputs, scalars }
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
    fn restore(&mut self, dir: &Path) -> Result<(), String> {
        let state: SkillState = read_json(dir, "skill.json")?;
        let net = |name: &'static str| move |e: NetError| format!("{}: {e}", dir.join(format!("{name}.bpk")).display());
        let high_bytes = read_record(dir, "high")?;
        let high = match self.high.clone().expect("high-level model") {
            High::Single(high) => High::Single(nets::load_bytes(high, &high_bytes).map_err(net("high"))?),
            High::Multi(high) => High::Multi(nets::load_bytes(high, &high_bytes).map_err(net("high"))?),
        };
        let low = match &self.low {
            Low::Residual(low) => Low::Residual(nets::load_bytes(low.clone(), &read_record(dir, "low")?).map_err(net("low"))?),
            Low::Direct(low) => Low::Direct(nets::load_bytes(low.clone(), &read_record(dir, "low")?).map_err(net("low"))?),
            Low::None => Low::None,
        };
        let rnd = match &self.rnd_predictor {
            Some(predictor) => Some((
                nets::load_bytes(predictor.clone(), &read_record(dir, "rnd_predictor")?).map_err(net("rnd_predictor"))?,
                nets::load_bytes(self.rnd_target.clone(), &read_record(dir, "rnd_target")?).map_err(net("rnd_target"))?,
            )),
            None => None,
        };
        let optimizer = |name: &str, fresh: ModuleOptimizer| -> Result<ModuleOptimizer, String> {
            crate::checkpoint::read_optimizer(dir, name, fresh).map_err(|e| e.to_string())
        };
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

/// What one RND training needs besides the networks: the epoch's (s, z) rows
/// (`[n, width]`, row-major), the settings and the update's threads.
struct RndTraining<'a> {
    inputs: &'a [f32],
    width: usize,
    dsr: &'a praxis_proto::config::DsrConfig,
    threads: usize,
    device: &'a Device,
}

/// `rnd_rounds` passes of the predictor over every (s, z) of the epoch, minibatches of
/// [`RND_MINIBATCH`] data-parallel over the threads; returns the predictor and the mean
/// error after them. The target is frozen, so its outputs are computed once for the epoch's
/// inputs (one pass on the plain device) and read per minibatch.
fn train_predictor(
    mut predictor: Mlp,
    target: &Mlp,
    optimizer: &mut ModuleOptimizer,
    training: &RndTraining<'_>,
    rng: &mut Rng,
) -> (Mlp, f64) {
    let (inputs, width, device) = (training.inputs, training.width, training.device);
    let n = inputs.len() / width;
    if n == 0 {
        return (predictor, 0.0);
    }
    let inner = device.clone().inner();
    let goals = to_vec(target.forward(tensor2(inputs.to_vec(), n, width, &inner)));
    let mut order: Vec<usize> = (0..n).collect();
    for _ in 0..training.dsr.rnd_rounds {
        rng.shuffle(&mut order);
        for chunk in order.chunks(RND_MINIBATCH) {
            let rows = |source: &[f32], w: usize| praxis_policy::math::gather_rows(source, w, chunk);
            let (x, goal) = (rows(inputs, width), rows(&goals, RND_OUT));
            let scale = 1.0 / (chunk.len() * RND_OUT) as f64;
            // The MSE over the minibatch, as the sum of its shards' parts.
            let (grads, _) = parallel::gradients(&predictor, chunk.len(), training.threads, |predictor, range| {
                let m = range.len();
                let x = tensor2(x[range.start * width..range.end * width].to_vec(), m, width, device);
                let goal = tensor2(goal[range.start * RND_OUT..range.end * RND_OUT].to_vec(), m, RND_OUT, device);
                let loss = (predictor.forward(x) - goal).square().sum() * scale;
                (GradientsParams::from_grads(loss.backward(), predictor), ())
            });
            predictor = optimizer.step(training.dsr.rnd_learning_rate, predictor, grads);
        }
    }
    let predicted = to_vec(predictor.valid().forward(tensor2(inputs.to_vec(), n, width, &inner)));
    (predictor, math::rnd_error_mean(&predicted, &goals, RND_OUT))
}

struct Built {
    histograms: BTreeMap<String, Vec<f64>>,
    high: Batch,
    low: Batch,
    rnd_inputs: Vec<f32>,
    scalars: BTreeMap<String, f64>,
}

/// The algos this module serves.
pub const ALGOS: &[Algo] =
    &[Algo::Dsr, Algo::NoRefinement, Algo::DirectRefinement, Algo::Reskill, Algo::Spirl, Algo::Multires, Algo::MultiresDsr];

/// The learner of a run of one of [`ALGOS`].
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn super::Algorithm>, String> {
    Ok(Box::new(SkillLearner::new(config, device)?))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::skills::{Demos, PretrainConfig, pretrain};
    use praxis_proto::config::DsrConfig;
    use praxis_proto::frame::{EPOCH_CUT, SUCCESS, Segment, TERMINATED};
    use praxis_proto::weights::Blob;
    use praxis_proto::weights::encode_blob;

    const H: usize = 5;

    /// 20 random 12-step episodes of slippery_push's shapes (obs 25, act 4), from `seed`.
    fn random_demos(seed: u64) -> (Vec<f32>, Vec<f32>, Vec<i64>, Vec<i32>) {
        let mut rng = Rng::new(seed);
        let (mut obs, mut actions, mut ends) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..20 {
            for _ in 0..12 {
                obs.extend((0..25).map(|_| rng.normal() as f32));
                actions.extend((0..4).map(|_| rng.range(-1.0, 1.0) as f32));
            }
            ends.push(obs.len() as i64 / 25);
        }
        let tasks = vec![0; ends.len()];
        (obs, actions, ends, tasks)
    }

    /// A small skills file for slippery_push's 25-dimensional observations.
    pub(crate) fn skills_file(dir: &std::path::Path) -> std::path::PathBuf {
        let (obs, actions, ends, tasks) = random_demos(3);
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 25, act_dim: 4 };
        let config = PretrainConfig { horizon: H, steps: 5, bc_steps: 2, hidden: 16, encoder_hidden: 16, batch: 8, ..Default::default() };
        let out = pretrain(&demos, &["slippery_push".into()], "block", 1, &config, None, &mut |_, _, _, _| {}).unwrap();
        let path = dir.join("skills.bin");
        std::fs::write(&path, out.file).unwrap();
        path
    }

    /// A one-actor, one-epoch run of `algo` on downstream slippery_push with `skills`
    /// (64 steps, segments of H), its folder under `dir`.
    pub(crate) fn run_config(algo: Algo, skills: std::path::PathBuf, dir: &std::path::Path) -> RunConfig {
        RunConfig {
            run_id: "hier-test".into(),
            task: praxis_proto::config::Task::SlipperyPush,
            variant: praxis_proto::config::Variant::Downstream,
            algo,
            actors: 1,
            envs_per_actor: 1,
            epochs: 1,
            steps_per_epoch: 64,
            seed: 1,
            segment_steps: H as u32,
            run_dir: dir.join("run"),
            skills,
            dsr: DsrConfig::for_task(praxis_proto::config::Task::SlipperyPush),
            env: Default::default(),
            tensorboard_images: 0,
            max_actors: 0,
            instance: String::new(),
            learner_threads: 1,
            actor_patience_s: 0.0,
            keep_checkpoints: 0,
            ..RunConfig::default()
        }
    }

    fn learner(algo: Algo, objective: SkillObjective) -> (SkillLearner, tempdir::Dir) {
        let dir = tempdir::Dir::new(algo.name());
        let skills = skills_file(&dir.0);
        let mut config = run_config(algo, skills, &dir.0);
        config.dsr.skill_objective = objective;
        config.validate().unwrap();
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 1);
        (SkillLearner::new(&config, &device).unwrap(), dir)
    }

    pub(crate) mod tempdir {
        pub struct Dir(pub std::path::PathBuf);
        impl Dir {
            pub fn new(tag: &str) -> Self {
                let path = std::env::temp_dir().join(format!("praxis-hier-{tag}-{}-{:?}", std::process::id(), std::thread::current().id()));
                std::fs::create_dir_all(&path).unwrap();
                Self(path)
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    /// A segment of `steps` steps with skill `skill` (every z component), reward 1 at `reward_at`.
    fn segment(episode: u64, index: u32, steps: usize, flags: u16, skill: f32, reward_at: Option<usize>) -> Segment {
        let aux = Aux { latent: 4, act: 4 };
        let mut s = Segment {
            policy_version: 1,
            actor_id: 0,
            env_id: 0,
            episode_id: episode,
            segment_index: index,
            flags,
            obs: (0..steps * 25).map(|i| ((i * 7 + index as usize) % 11) as f32 * 0.1).collect(),
            actions: (0..steps * 4).map(|i| (i % 3) as f32 * 0.1).collect(),
            log_probs: vec![-2.0; steps],
            rewards: (0..steps).map(|t| if Some(t) == reward_at { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![0.3; 25],
        };
        for _ in 0..steps {
            aux.write(&mut s.aux, &[skill; 4], &[0.1, -0.1, 0.2, 0.0], 0.5, -1.0 - skill, 0.01);
        }
        s
    }

    #[test]
    fn ta_mdp_transitions_are_built_from_segments_with_truncation_bootstraps() {
        let (learner, _dir) = learner(Algo::Dsr, SkillObjective::PerStep);
        // Episode 0: three skills, the last cut short by success. Episode 1: two skills,
        // then the epoch ends (bootstrap from next_obs).
        let groups = vec![
            SegmentGroup {
                segments: vec![
                    segment(0, 0, H, 0, 0.1, None),
                    segment(0, 1, H, 0, 0.2, Some(3)),
                    segment(0, 2, 2, TERMINATED | SUCCESS, 0.3, Some(1)),
                ],
            },
            SegmentGroup { segments: vec![segment(1, 0, H, 0, 0.4, None), segment(1, 1, H, EPOCH_CUT, 0.5, None)] },
        ];
        let built = learner.build(&groups);
        assert_eq!(built.high.len(), 5, "one TA-MDP transition per segment");
        assert_eq!(&built.high.actions[..4], &[0.1; 4], "the action of the TA-MDP is z");
        assert_eq!(built.high.log_probs, vec![-1.1, -1.2, -1.3, -1.4, -1.5]);
        // Reference: GAE over the segments' reward sums with γ̃, V_h of each first state,
        // 0 after the termination and V_h(next_obs) after the epoch cut.
        let gamma = learner.config.ppo.gamma as f32;
        let lambda = learner.config.ppo.gae_lambda as f32;
        let firsts: Vec<f32> = groups.iter().flat_map(|g| g.segments.iter().flat_map(|s| s.obs[..25].to_vec())).collect();
        let values = learner.high_values(&learner.normalised(&firsts));
        let boot = learner.high_values(&learner.normalised(&[0.3; 25]))[0];
        let (adv0, _) = math::gae(&[0.0, 1.0, 1.0], &values[..3], 0.0, gamma, lambda);
        let (adv1, _) = math::gae(&[0.0, 0.0], &values[3..], boot, gamma, lambda);
        let reference: Vec<f32> = adv0.into_iter().chain(adv1).collect();
        assert_eq!(built.high.advantages.len(), reference.len(), "one advantage per TA-MDP transition");
        for (a, b) in built.high.advantages.iter().zip(&reference) {
            assert!((a - b).abs() < 1e-5, "{:?} vs {reference:?}", built.high.advantages);
        }
        // The low level sees every step, with input (s, z, a_dec) and the recorded â.
        assert_eq!(built.low.len(), 5 + 5 + 2 + 5 + 5);
        assert_eq!(built.low.obs_dim, 25 + 4 + 4);
        assert_eq!(built.rnd_inputs.len(), 22 * (25 + 4));
    }

    #[test]
    fn the_segment_objective_shapes_each_skills_last_reward() {
        let (learner, _dir) = learner(Algo::Dsr, SkillObjective::Segment);
        let groups =
            vec![SegmentGroup { segments: vec![segment(0, 0, H, 0, 0.1, None), segment(0, 1, 3, TERMINATED | SUCCESS, 0.2, Some(2))] }];
        let built = learner.build(&groups);
        // Segment 0's last reward gains γ̃ · R̃_1 = γ̃ · 1; each segment is its own rollout.
        let gamma = learner.config.ppo.gamma as f32;
        let lambda = learner.config.ppo.gae_lambda as f32;
        let shaped = math::segment_shaped_rewards(&[&[0.0; 5], &[0.0, 0.0, 1.0]], 0.0, gamma);
        assert!((shaped[0][4] - gamma).abs() < 1e-6);
        let values = &built.low.values;
        let (a0, _) = math::gae(&shaped[0], &values[..5], 0.0, 1.0, lambda);
        let (a1, _) = math::gae(&shaped[1], &values[5..], 0.0, 1.0, lambda);
        let reference: Vec<f32> = a0.into_iter().chain(a1).collect();
        assert_eq!(built.low.advantages.len(), reference.len(), "one advantage per low-level step");
        for (a, b) in built.low.advantages.iter().zip(&reference) {
            assert!((a - b).abs() < 1e-5, "{:?} vs {reference:?}", built.low.advantages);
        }
    }

    #[test]
    fn a_refined_state_skill_pair_gets_alpha_near_alpha_max_and_a_novel_one_near_zero() {
        let (mut learner, _dir) = learner(Algo::Dsr, SkillObjective::PerStep);
        let mut rng = Rng::new(11);
        let n = 256;
        let obs: Vec<f32> = (0..n * 25).map(|_| (0.5 * rng.normal()) as f32).collect();
        let z: Vec<f32> = (0..n * 4).map(|_| (0.5 * rng.normal()) as f32).collect();
        // Refined: the same pairs, seen epoch after epoch (rnd_rounds passes each).
        for _ in 0..40 {
            learner.train_rnd(&obs, &z, &mut rng);
        }
        // What the actors run: the published weights.
        let sections = learner.sections(0).unwrap();
        let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        let blob = encode_blob(&refs);
        let actor = HierActor::from_blob(&Blob::parse(&blob).unwrap(), 25, 4).unwrap();
        let alpha_max = learner.config.dsr.alpha_max as f32;
        let trained = actor.step(&obs[..32 * 25], &z[..32 * 4], &mut rng).alpha;
        let novel_obs: Vec<f32> = (0..32 * 25).map(|_| (2.0 + rng.normal()) as f32).collect();
        let novel_z: Vec<f32> = (0..32 * 4).map(|_| (3.0 + rng.normal()) as f32).collect();
        let novel = actor.step(&novel_obs, &novel_z, &mut rng).alpha;
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        assert!(mean(&trained) > 0.9 * alpha_max, "trained α {trained:?}");
        assert!(mean(&novel) < 0.1 * alpha_max, "novel α {novel:?}");
        // And the executed action is a_dec + α â.
        let step = actor.step(&obs[..25], &z[..4], &mut rng);
        for d in 0..4 {
            let expected = step.a_dec[d] + step.alpha[0] * step.recorded[d];
            assert!((step.env_actions[d] - expected).abs() < 1e-6);
        }
    }

    /// The three updates run at once on two threads, in turn on one; each has its own
    /// random stream either way, so the epoch's numbers are the same bits.
    #[test]
    fn one_and_two_update_threads_give_the_same_update() {
        let groups: Vec<SegmentGroup> = (0..40)
            .map(|e| SegmentGroup {
                segments: vec![segment(e, 0, H, 0, 0.1 * e as f32, Some(e as usize % H)), segment(e, 1, H, EPOCH_CUT, 0.2, None)],
            })
            .collect();
        // One skills file and one set of starting weights for both (tests on other threads
        // draw from the same device stream, so two constructions need not agree).
        let (source, _source_dir) = learner(Algo::Dsr, SkillObjective::PerStep);
        let records_dir = tempdir::Dir::new("dsr-records");
        let records = records_dir.0.clone();
        std::fs::create_dir_all(&records).unwrap();
        for (name, bytes) in source.records().unwrap() {
            std::fs::write(records.join(name), bytes).unwrap();
        }
        let run = |threads: u32| {
            // The same skills file (decoder, prior) and the same weights.
            let config = RunConfig { learner_threads: threads, ..source.config.clone() };
            let device = Device::flex().autodiff();
            // Construction draws weights (then replaced): from the stream held, not racing
            // the other tests' seeded constructions.
            let seeded = praxis_policy::nets::seed(&device, 0);
            let mut learner = SkillLearner::new(&config, &device).unwrap();
            drop(seeded);
            learner.restore(&records).unwrap();
            let mut rng = Rng::new(3);
            let first = learner.update_groups(&groups, &mut rng);
            let second = learner.update_groups(&groups, &mut rng);
            let data = |u: HierUpdate| {
                u.scalars.into_iter().filter(|(k, _)| !k.starts_with("time/")).map(|(k, v)| (k, v.to_bits())).collect::<Vec<_>>()
            };
            // Every weight of the three networks (records would differ by their random
            // parameter ids).
            let mut weights = Weights(Vec::new());
            match learner.high.as_ref().unwrap() {
                High::Single(high) => high.visit(&mut weights),
                High::Multi(high) => high.visit(&mut weights),
            }
            if let Low::Residual(low) = &learner.low {
                low.visit(&mut weights);
            }
            learner.rnd_predictor.as_ref().unwrap().visit(&mut weights);
            (data(first), data(second), weights.0, rng.state())
        };
        struct Weights(Vec<u32>);
        impl burn::module::ModuleVisitor for Weights {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.extend(to_vec(param.val()).iter().map(|v| v.to_bits()));
            }
        }
        let (one, two) = (run(1), run(2));
        assert!(one.0.iter().any(|(k, _)| k == "low/policy_loss") && one.0.iter().any(|(k, _)| k == "rnd/error_after"));
        for (a, b) in one.0.iter().zip(&two.0).chain(one.1.iter().zip(&two.1)) {
            assert_eq!(a, b, "one thread and two threads differ: {} = {} vs {}", a.0, f64::from_bits(a.1), f64::from_bits(b.1));
        }
        assert!(!one.2.is_empty());
        assert!(one == two, "one thread and two threads differ");
    }

    #[test]
    fn every_algo_publishes_weights_its_actors_can_run() {
        for (algo, low) in [
            (Algo::Dsr, LowMode::Residual),
            (Algo::Reskill, LowMode::Residual),
            (Algo::DirectRefinement, LowMode::Direct),
            (Algo::NoRefinement, LowMode::Fixed),
            (Algo::Spirl, LowMode::Fixed),
        ] {
            let (mut learner, _dir) = learner(algo, SkillObjective::PerStep);
            let groups = vec![SegmentGroup { segments: vec![segment(0, 0, H, 0, 0.1, Some(2)), segment(0, 1, H, EPOCH_CUT, 0.2, None)] }];
            let update = learner.update_groups(&groups, &mut Rng::new(1));
            assert!(update.scalars.contains_key("high/policy_loss"), "{algo}");
            assert_eq!(update.scalars.contains_key("low/policy_loss"), low != LowMode::Fixed, "{algo}");
            assert_eq!(update.scalars.contains_key("rnd/error_after"), algo == Algo::Dsr, "{algo}");
            let sections = learner.sections(30_000).unwrap();
            let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
            let blob = encode_blob(&refs);
            let actor = HierActor::from_blob(&Blob::parse(&blob).unwrap(), 25, 4).unwrap();
            assert_eq!(actor.spec.low, low, "{algo}");
            let step = actor.step(&[0.1; 50], &[0.0; 8], &mut Rng::new(2));
            assert_eq!((step.env_actions.len(), step.log_probs.len()), (8, 2), "{algo}");
            if algo == Algo::Reskill {
                // ReSkill's weight at 30 000 global steps: 2 000 steps of each of its 15
                // workers, with C = 18 000, k_s = 0.001, so still ≈ 0 (1.1e-7).
                let expected = math::reskill_weight(2_000.0, 0.001, 18_000.0) as f32;
                assert!(expected < 1e-6 && expected > 0.0);
                assert!((step.alpha[0] - expected).abs() < 1e-6);
            }
            if low == LowMode::Fixed {
                assert_eq!(step.env_actions, step.a_dec, "{algo} executes the skills unchanged");
            }
        }
    }

    /// ReSkill's schedule runs on the per-worker clock of its public code: with 15 workers
    /// the weight is ½ at 15 × C global steps, not at C.
    #[test]
    fn reskill_weight_follows_the_per_worker_clock() {
        let (mut learner, _dir) = learner(Algo::Reskill, SkillObjective::PerStep);
        let alpha = |learner: &SkillLearner, steps: u64| match learner.mix(steps) {
            Mix::Fixed { alpha } => alpha,
            other => panic!("reskill mixes by a fixed weight, got {other:?}"),
        };
        assert_eq!(learner.config.dsr.reskill_workers, 15);
        assert!((alpha(&learner, 15 * 18_000) - 0.5).abs() < 1e-12);
        assert!(alpha(&learner, 18_000) < 1e-5, "{}", alpha(&learner, 18_000));
        learner.config.dsr.reskill_workers = 1;
        assert!((alpha(&learner, 18_000) - 0.5).abs() < 1e-12);
    }

    /// SPiRL's KL coefficient does not adapt while π_h is not trained (critic warm-up),
    /// and adapts by the ×2 / ÷2 rule from the first update that trains it.
    #[test]
    fn spirl_coefficient_adapts_only_after_the_critic_warm_up() {
        let (mut learner, _dir) = learner(Algo::Spirl, SkillObjective::PerStep);
        let initial = learner.config.dsr.spirl_kl_coef;
        let target = learner.config.dsr.spirl_target_kl;
        let groups = vec![SegmentGroup { segments: vec![segment(0, 0, H, 0, 0.1, Some(2)), segment(0, 1, H, EPOCH_CUT, 0.2, None)] }];
        let mut rng = Rng::new(3);
        for epoch in 0..learner.config.dsr.critic_warmup_epochs {
            let update = learner.update_groups(&groups, &mut rng);
            assert_eq!(update.scalars["high/prior_kl_coef"], initial, "warm-up epoch {epoch}");
        }
        let update = learner.update_groups(&groups, &mut rng);
        let kl = update.scalars.get("high/prior_kl").copied().unwrap_or(0.0);
        let want = if kl > 1.5 * target {
            initial * 2.0
        } else if kl < target / 1.5 {
            initial / 2.0
        } else {
            initial
        };
        assert_eq!(update.scalars["high/prior_kl_coef"], want, "after the warm-up (KL {kl})");
    }

    #[test]
    fn aux_rows_round_trip() {
        let aux = Aux { latent: 2, act: 3 };
        let mut row = Vec::new();
        aux.write(&mut row, &[1.0, 2.0], &[3.0, 4.0, 5.0], 0.5, -1.5, 0.02);
        assert_eq!(row.len(), aux.dim());
        assert_eq!((aux.z(&row), aux.a_dec(&row)), (&[1.0, 2.0][..], &[3.0, 4.0, 5.0][..]));
        assert_eq!((aux.alpha(&row), aux.log_prob_high(&row), aux.rnd_error(&row)), (0.5, -1.5, 0.02));
        assert_eq!(concat_rows(&[(&[1.0, 2.0], 1), (&[3.0, 4.0, 5.0, 6.0], 2)], 2), vec![1.0, 3.0, 4.0, 2.0, 5.0, 6.0]);
    }

    #[test]
    fn a_checkpoint_restores_every_network_and_optimizer() {
        let (mut learner, dir) = learner(Algo::Dsr, SkillObjective::PerStep);
        let groups = vec![SegmentGroup { segments: vec![segment(0, 0, H, 0, 0.1, Some(2)), segment(0, 1, H, EPOCH_CUT, 0.2, None)] }];
        learner.update_groups(&groups, &mut Rng::new(1));
        let records = learner.records().unwrap();
        let ckpt = dir.0.join("ckpt");
        std::fs::create_dir_all(&ckpt).unwrap();
        for (name, bytes) in &records {
            std::fs::write(ckpt.join(name), bytes).unwrap();
        }
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 77);
        let mut fresh = SkillLearner::new(&learner.config, &device).unwrap();
        assert_ne!(fresh.sections(0).unwrap(), learner.sections(0).unwrap(), "an update changed the weights");
        fresh.restore(&ckpt).unwrap();
        assert_eq!((fresh.epochs_done, fresh.spirl_coef), (learner.epochs_done, learner.spirl_coef), "skill.json came back");
        let differing = |a: &SkillLearner, b: &SkillLearner| -> Vec<String> {
            let (a, b) = (a.sections(0).unwrap(), b.sections(0).unwrap());
            a.iter().zip(&b).filter(|(x, y)| x != y).map(|(x, _)| x.0.clone()).collect()
        };
        assert_eq!(differing(&fresh, &learner), Vec::<String>::new());
        // The same next update from both: the optimizer state came back too.
        let a = learner.update_groups(&groups, &mut Rng::new(2));
        let b = fresh.update_groups(&groups, &mut Rng::new(2));
        assert_eq!(a.scalars["low/policy_loss"], b.scalars["low/policy_loss"]);
        assert_eq!(differing(&fresh, &learner), Vec::<String>::new());
        std::fs::remove_file(ckpt.join("high_optimizer.bpk")).unwrap();
        let before = fresh.sections(0).unwrap();
        assert!(fresh.restore(&ckpt).unwrap_err().contains("high_optimizer.bpk"));
        assert_eq!(fresh.sections(0).unwrap(), before, "a failed restore changes nothing");
    }

    /// A small multi-resolution skills file (horizons 3 and 5) for slippery_push.
    pub(crate) fn multires_skills_file(dir: &std::path::Path) -> std::path::PathBuf {
        let (obs, actions, ends, tasks) = random_demos(4);
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 25, act_dim: 4 };
        let config = PretrainConfig { steps: 5, bc_steps: 2, hidden: 16, encoder_hidden: 16, batch: 8, ..Default::default() };
        let out =
            crate::skills::pretrain_multires(&demos, &["slippery_push".into()], "block", 1, &config, &[3, H], None, &mut |_, _, _, _| {})
                .unwrap();
        let path = dir.join("multires.bin");
        std::fs::write(&path, out.file).unwrap();
        path
    }

    fn multires_learner(algo: Algo) -> (SkillLearner, tempdir::Dir) {
        let (single, dir) = learner(Algo::NoRefinement, SkillObjective::PerStep);
        let config = RunConfig { algo, skills: multires_skills_file(&dir.0), ..single.config.clone() };
        config.validate().unwrap();
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 1);
        (SkillLearner::new(&config, &device).unwrap(), dir)
    }

    /// A multi-resolution segment: code z ⊕ one-hot(c) of 2 resolutions, `steps` steps.
    fn multires_segment(episode: u64, index: u32, steps: usize, flags: u16, c: usize, reward_at: Option<usize>) -> Segment {
        let aux = Aux { latent: 6, act: 4 };
        let mut s = segment(episode, index, steps, flags, 0.0, reward_at);
        s.aux.clear();
        let mut code = [0.1, -0.2, 0.3, 0.0, 0.0, 0.0];
        code[4 + c] = 1.0;
        for _ in 0..steps {
            aux.write(&mut s.aux, &code, &[0.1, -0.1, 0.2, 0.0], 0.5, -1.0 - c as f32, 0.01);
        }
        s
    }

    #[test]
    fn the_factorised_log_prob_matches_its_reference_and_gates_the_unchosen_heads() {
        let (learner, _dir) = multires_learner(Algo::Multires);
        let Some(High::Multi(high)) = learner.high.clone() else { panic!("a multires learner should have a multi-resolution π_h") };
        let device = learner.device.clone();
        let (n, l, r) = (6, 4, 2);
        let obs: Vec<f32> = (0..n * 25).map(|i| ((i * 13) % 17) as f32 * 0.1 - 0.8).collect();
        // Every row chose resolution 0.
        let mut actions = Vec::new();
        for row in 0..n {
            actions.extend((0..l).map(|d| (row * l + d) as f32 * 0.05 - 0.3));
            actions.extend([1.0, 0.0]);
        }
        let terms =
            nets::PolicyValue::policy_terms(&high, tensor2(obs.clone(), n, 25, &device), tensor2(actions.clone(), n, l + r, &device));
        // Reference: log softmax of the logits at c, plus the chosen head's Gaussian log-density.
        let inner = device.clone().inner();
        let valid = high.valid();
        let logits = to_vec(valid.choice.forward(tensor2(obs.clone(), n, 25, &inner)));
        let means = to_vec(valid.heads[0].mean.forward(tensor2(obs.clone(), n, 25, &inner)));
        let log_std = to_vec(valid.heads[0].log_std.val());
        let got = to_vec(terms.log_prob.clone());
        for row in 0..n {
            let log_c = praxis_policy::hippo::log_softmax_rows(&logits[row * r..(row + 1) * r], r)[0];
            let log_z = praxis_policy::math::gaussian_log_prob(
                &actions[row * (l + r)..row * (l + r) + l],
                &means[row * l..(row + 1) * l],
                &log_std,
            );
            assert!((f64::from(got[row]) - (log_c + log_z)).abs() < 1e-4, "row {row}: {} vs {}", got[row], log_c + log_z);
        }
        // The entropy is every head's (state-independent), none of the choice.
        let entropy: f64 = valid.heads.iter().map(|h| praxis_policy::math::gaussian_entropy(&to_vec(h.log_std.val()))).sum();
        assert!((f64::from(to_vec(terms.entropy.clone())[0]) - entropy).abs() < 1e-4);
        // The gradient of the summed log-density: the chosen head and the choice learn, the
        // other head gets none.
        let grads = GradientsParams::from_grads(terms.log_prob.sum().backward(), &high);
        struct Norm<'a>(&'a GradientsParams, f64);
        impl burn::module::ModuleVisitor for Norm<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = self.0.get::<D>(param.id) {
                    self.1 += f64::from(g.square().sum().into_scalar::<f32>());
                }
            }
        }
        let norm = |module: &dyn Fn(&mut Norm<'_>)| {
            let mut visitor = Norm(&grads, 0.0);
            module(&mut visitor);
            visitor.1
        };
        assert!(norm(&|v| high.heads[0].visit(v)) > 0.0, "the chosen head learns");
        assert!(norm(&|v| high.choice.visit(v)) > 0.0, "the choice learns");
        assert_eq!(norm(&|v| high.heads[1].visit(v)), 0.0, "the unchosen head gets no policy gradient");
    }

    #[test]
    fn multires_transitions_of_mixed_durations_discount_by_their_length() {
        let (learner, _dir) = multires_learner(Algo::MultiresDsr);
        // Episode 0: a 3-step skill, a 5-step one, a 2-step one cut by success. Episode 1:
        // a 5-step skill, then a 3-step one cut by the epoch (bootstrap from next_obs).
        let groups = vec![
            SegmentGroup {
                segments: vec![
                    multires_segment(0, 0, 3, 0, 0, None),
                    multires_segment(0, 1, H, 0, 1, Some(3)),
                    multires_segment(0, 2, 2, TERMINATED | SUCCESS, 1, Some(1)),
                ],
            },
            SegmentGroup { segments: vec![multires_segment(1, 0, H, 0, 1, None), multires_segment(1, 1, 3, EPOCH_CUT, 0, None)] },
        ];
        let built = learner.build(&groups);
        assert_eq!((built.high.len(), built.high.act_dim), (5, 6), "one transition per chosen skill; its action is the code");
        let (gamma, lambda) = (learner.config.ppo.gamma as f32, learner.config.ppo.gae_lambda as f32);
        let h_ref = learner.config.dsr.reference_horizon as f32;
        let firsts: Vec<f32> = groups.iter().flat_map(|g| g.segments.iter().flat_map(|s| s.obs[..25].to_vec())).collect();
        let values = learner.high_values(&learner.normalised(&firsts));
        let boot = learner.high_values(&learner.normalised(&[0.3; 25]))[0];
        let reference: Vec<f64> = [
            math::gae_discounted_reference(
                &[0.0, 1.0, 1.0],
                &math::ta_discounts(&[3, 5, 2], gamma, h_ref),
                &values[..3],
                0.0,
                f64::from(lambda),
            ),
            math::gae_discounted_reference(&[0.0, 0.0], &math::ta_discounts(&[5, 3], gamma, h_ref), &values[3..], boot, f64::from(lambda)),
        ]
        .concat();
        for (a, b) in built.high.advantages.iter().zip(&reference) {
            assert!((f64::from(*a) - b).abs() < 1e-5, "{:?} vs {reference:?}", built.high.advantages);
        }
        assert_ne!(math::ta_discounts(&[3], gamma, h_ref)[0], gamma, "a 3-step skill is discounted less than γ̃");
        // The residual and RND read (s, code, a_dec) and (s, code).
        assert_eq!((built.low.obs_dim, built.low.len()), (25 + 6 + 4, 3 + 5 + 2 + 5 + 3));
        assert_eq!(built.rnd_inputs.len(), 18 * (25 + 6));
        // The choice histogram: decisions, env steps and successes per resolution.
        let s = &built.scalars;
        assert_eq!((s["choice/frac_h3"], s["choice/frac_h5"]), (0.4, 0.6));
        assert_eq!((s["choice/steps_frac_h3"], s["choice/steps_frac_h5"]), (6.0 / 18.0, 12.0 / 18.0));
        assert_eq!((s["choice/success_frac_h5"], s["choice/duration_mean"]), (1.0, 18.0 / 5.0));
    }

    #[test]
    fn multires_algos_publish_weights_whose_skills_run_their_own_horizon() {
        for (algo, low) in [(Algo::Multires, LowMode::Fixed), (Algo::MultiresDsr, LowMode::Residual)] {
            let (mut learner, _dir) = multires_learner(algo);
            let groups = vec![SegmentGroup {
                segments: vec![multires_segment(0, 0, 3, 0, 0, Some(1)), multires_segment(0, 1, H, EPOCH_CUT, 1, None)],
            }];
            let update = learner.update_groups(&groups, &mut Rng::new(1));
            assert!(update.scalars.contains_key("high/policy_loss") && update.scalars.contains_key("choice/frac_h3"), "{algo}");
            assert_eq!(update.scalars.contains_key("rnd/error_after"), algo == Algo::MultiresDsr, "{algo}");
            let sections = learner.sections(0).unwrap();
            let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
            let blob = encode_blob(&refs);
            let mut actor = HierActor::from_blob(&Blob::parse(&blob).unwrap(), 25, 4).unwrap();
            assert_eq!((actor.spec.low, actor.spec.horizons.clone(), actor.spec.code_dim()), (low, vec![3, H], 6), "{algo}");
            let obs: Vec<f32> = (0..64 * 25).map(|i| ((i * 7) % 11) as f32 * 0.1 - 0.5).collect();
            let (codes, log_probs) = actor.sample_skills(&obs, &mut Rng::new(5));
            let mut counts = [0; 2];
            for code in codes.chunks(6) {
                assert_eq!(code[4] + code[5], 1.0, "one resolution chosen: {code:?}");
                counts[actor.spec.choice_of(code)] += 1;
                assert_eq!(actor.spec.horizon_of(code), Some([3, H][actor.spec.choice_of(code)]));
            }
            assert!(counts[0] > 10 && counts[1] > 10, "a near-uniform initial choice: {counts:?}");
            assert!(log_probs.iter().all(|lp| lp.is_finite()));
            let step = actor.step(&obs, &codes, &mut Rng::new(6));
            assert_eq!(step.env_actions.len(), 64 * 4);
            if low == LowMode::Fixed {
                assert_eq!(step.env_actions, step.a_dec, "{algo} executes the chosen skills unchanged");
            }
            // Each row ran its chosen resolution's decoder.
            let skills = crate::skills::load(&SkillsFile::read(&learner.config.skills).unwrap(), &Device::flex()).unwrap();
            for row in [0, 1, 2, 3] {
                let code = &codes[row * 6..(row + 1) * 6];
                let x = concat_rows(&[(&obs[row * 25..(row + 1) * 25], 25), (&code[..4], 4)], 1);
                let decoded = to_vec(skills::decode(&skills.decoders[actor.spec.choice_of(code)], tensor2(x, 1, 29, &Device::flex())));
                assert_eq!(&step.a_dec[row * 4..(row + 1) * 4], &decoded[..], "row {row}");
            }
            actor.deterministic = true;
            let (a, _) = actor.sample_skills(&obs[..25], &mut Rng::new(1));
            let (b, _) = actor.sample_skills(&obs[..25], &mut Rng::new(2));
            assert_eq!(a, b, "deterministic: the most probable resolution and its head's mean");
        }
        // One-resolution skills are refused by the multi-resolution algos, and the converse.
        let (single, _dir) = learner(Algo::Dsr, SkillObjective::PerStep);
        let config = RunConfig { algo: Algo::Multires, ..single.config.clone() };
        let device = Device::flex().autodiff();
        assert!(SkillLearner::new(&config, &device).err().unwrap().contains("--horizons"));
    }

    #[test]
    fn a_multires_checkpoint_restores_the_choice_and_every_head() {
        let (mut learner, dir) = multires_learner(Algo::MultiresDsr);
        let groups =
            vec![SegmentGroup { segments: vec![multires_segment(0, 0, 3, 0, 0, Some(2)), multires_segment(0, 1, H, EPOCH_CUT, 1, None)] }];
        for _ in 0..3 {
            learner.update_groups(&groups, &mut Rng::new(1));
        }
        let ckpt = dir.0.join("ckpt");
        std::fs::create_dir_all(&ckpt).unwrap();
        for (name, bytes) in learner.records().unwrap() {
            std::fs::write(ckpt.join(name), bytes).unwrap();
        }
        let device = Device::flex().autodiff();
        let _seeded = praxis_policy::nets::seed(&device, 78);
        let mut fresh = SkillLearner::new(&learner.config, &device).unwrap();
        fresh.restore(&ckpt).unwrap();
        assert_eq!(fresh.sections(0).unwrap(), learner.sections(0).unwrap());
        let a = learner.update_groups(&groups, &mut Rng::new(2));
        let b = fresh.update_groups(&groups, &mut Rng::new(2));
        assert_eq!(a.scalars["high/policy_loss"], b.scalars["high/policy_loss"]);
    }
}
