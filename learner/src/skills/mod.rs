//! Skill extraction (docs/algorithms.md, skill extraction): a skill VAE over H-step demonstration segments
//! with an LSTM posterior q(z | s_{0:H-1}, a_{0:H-1}), a closed-loop decoder π_off(a | s, z)
//! (the base low-level policy), KL to N(0, I) weighted by β, and a skill prior p(z | s_0)
//! trained on the gradient-stopped posterior sample. Also behaviour-cloned flat policies
//! per task for `ppo_bc`. The result is a [`praxis_proto::skills::SkillsFile`].
//!
//! Observations are normalised with the dataset's statistics, which travel in the skills
//! file and stay frozen for every network of a skill-based run (the decoder and the
//! prior-initialised high-level policy were trained on them).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Lstm, LstmConfig};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use std::collections::BTreeMap;

use burn::tensor::{Device, Tensor};
use praxis_proto::skills::{SKILLS_FORMAT, SkillsFile, SkillsMeta, SkillsValidation, TaskValidation};

use crate::error::{PretrainError, SkillsError};
use crate::math::HALF_LN_2PI;
use crate::nets::{self, GaussianPolicy, Mlp, gaussian_log_prob_entropy, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::rng::Rng;
use praxis_policy::math;

mod dagger;
mod file;
mod vae;

pub use dagger::*;
pub use file::*;
pub use vae::*;

/// Hidden width of the behaviour-cloned policies: the flat PPO policy's default width,
/// so `ppo_bc` continues from them unchanged.
pub const BC_HIDDEN: usize = 64;

/// Demonstrations as flat arrays (the tensors of a `praxis demos` dataset).
#[derive(Debug, Clone, Copy)]
pub struct Demos<'a> {
    /// `[steps, obs_dim]`
    pub obs: &'a [f32],
    /// `[steps, act_dim]`
    pub actions: &'a [f32],
    /// Exclusive end of each episode in the step arrays.
    pub episode_ends: &'a [i64],
    /// Index into `task_names` per episode.
    pub task_id: &'a [i32],
    pub obs_dim: usize,
    pub act_dim: usize,
}

/// Settings of `praxis pretrain` (ReSkill/SPiRL-sized defaults, scaled to a CPU).
#[derive(Debug, Clone, PartialEq)]
pub struct PretrainConfig {
    pub horizon: usize,
    pub latent_dim: usize,
    pub hidden: usize,
    pub encoder_hidden: usize,
    pub beta: f64,
    pub steps: u64,
    pub batch: usize,
    pub learning_rate: f64,
    /// Steps of behaviour cloning per task on the demonstrations.
    pub bc_steps: u64,
    /// DAgger rounds after them, where an expert is given: each runs `dagger_episodes`
    /// episodes with the policy cloned so far, adds the visited states with the
    /// expert's labels to the data and trains `dagger_steps` more steps on all of it.
    pub dagger_rounds: u32,
    pub dagger_episodes: usize,
    pub dagger_steps: u64,
    /// Round r executes the expert's own action with probability `dagger_beta`^r (DAgger's
    /// β_i), the policy's otherwise.
    pub dagger_beta: f64,
    /// Fresh source episodes the final BC policy is evaluated on, where an expert is given
    /// (and the skills, as a policy).
    pub bc_eval_episodes: usize,
    /// DAgger rounds for the skills, where an expert is given (see `skill_dagger`): each
    /// runs `skill_dagger_episodes` source episodes per task with the skills as the policy
    /// (z drawn from the prior every H steps, the decoder's action), labels the visited
    /// states with the expert's action, adds their H-step windows to the training windows
    /// and trains the VAE and the prior `skill_dagger_steps` more steps on all of them.
    pub skill_dagger_rounds: u32,
    pub skill_dagger_episodes: usize,
    pub skill_dagger_steps: u64,
    /// Every n-th episode is held out for validation.
    pub holdout_every: usize,
    pub seed: u64,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        Self {
            horizon: praxis_proto::config::defaults::SKILL_HORIZON as usize,
            latent_dim: 4,
            hidden: 128,
            encoder_hidden: 128,
            beta: 1e-4,
            steps: 3000,
            batch: 128,
            learning_rate: 1e-3,
            bc_steps: 1500,
            dagger_rounds: 4,
            dagger_episodes: 100,
            dagger_steps: 1000,
            dagger_beta: 0.5,
            bc_eval_episodes: 100,
            skill_dagger_rounds: 0,
            skill_dagger_episodes: 100,
            skill_dagger_steps: 750,
            holdout_every: 10,
            seed: 1,
        }
    }
}

/// What one pretraining produced.
pub struct Pretrained {
    pub meta: SkillsMeta,
    /// The bytes of the skills file.
    pub file: Vec<u8>,
}

/// (first step, episode) of each window.
type Windows = Vec<(usize, usize)>;

/// The demonstrations split and normalised for pretraining.
struct Prepared {
    train_eps: Vec<usize>,
    val_eps: Vec<usize>,
    /// Every step of the training episodes.
    train_steps: Vec<usize>,
    normaliser: ObsNormaliser,
    /// Every observation, normalised with the training episodes' statistics.
    norm_obs: Vec<f32>,
}

impl Prepared {
    /// Checks the demonstrations and the settings for `horizons`, holds out every
    /// `holdout_every`-th episode and normalises with the rest's statistics.
    fn new(demos: &Demos<'_>, task_names: &[String], config: &PretrainConfig, horizons: &[usize]) -> Result<Self, PretrainError> {
        let steps = check(demos, task_names)?;
        let od = demos.obs_dim;
        if horizons.contains(&0) || config.latent_dim == 0 || config.batch == 0 || config.holdout_every < 2 {
            return Err(PretrainError::Settings(format!("pretrain settings out of range: {config:?}")));
        }
        let episodes = demos.episode_ends.len();
        let (train_eps, val_eps): (Vec<usize>, Vec<usize>) =
            (0..episodes).partition(|e| e % config.holdout_every != config.holdout_every - 1);
        let train_steps: Vec<usize> = train_eps.iter().flat_map(|&e| episode_range(demos, e)).collect();
        let mut normaliser = ObsNormaliser::new(od);
        let train_obs: Vec<f32> = train_steps.iter().flat_map(|&t| demos.obs[t * od..(t + 1) * od].iter().copied()).collect();
        normaliser.update(&train_obs);
        let mut norm_obs = demos.obs.to_vec();
        normaliser.apply(&mut norm_obs);
        debug_assert_eq!(norm_obs.len(), steps * od);
        Ok(Self { train_eps, val_eps, train_steps, normaliser, norm_obs })
    }

    /// The training and the validation windows of `horizon` steps.
    fn windows(&self, demos: &Demos<'_>, horizon: usize) -> Result<(Windows, Windows), PretrainError> {
        let train = windows(demos, horizon, &self.train_eps);
        let val = windows(demos, horizon, &self.val_eps);
        if train.is_empty() || val.is_empty() {
            return Err(PretrainError::Demos(format!(
                "{} episodes give no {horizon}-step windows for training and validation; record more episodes",
                demos.episode_ends.len()
            )));
        }
        Ok((train, val))
    }

    /// The training steps' mean action per dimension (the reconstruction baseline).
    fn mean_action(&self, demos: &Demos<'_>) -> Vec<f64> {
        let ad = demos.act_dim;
        (0..ad)
            .map(|d| self.train_steps.iter().map(|&t| f64::from(demos.actions[t * ad + d])).sum::<f64>() / self.train_steps.len() as f64)
            .collect()
    }
}

/// The steps of episode `episode`.
fn episode_range(demos: &Demos<'_>, episode: usize) -> std::ops::Range<usize> {
    (if episode == 0 { 0 } else { demos.episode_ends[episode - 1] as usize })..demos.episode_ends[episode] as usize
}

/// The demonstrations each task's BC policy was cloned on (its training episodes), raw,
/// as the sections `demos/<task>/obs` `[n, obs]` and `demos/<task>/actions` `[n, act]`:
/// what demonstration-guided RL keeps learning from after the cloning (`dapg`).
fn demo_sections(demos: &Demos<'_>, task_names: &[String], prepared: &Prepared) -> Vec<(String, Vec<u8>)> {
    let (od, ad) = (demos.obs_dim, demos.act_dim);
    let mut sections = Vec::new();
    for (t, name) in task_names.iter().enumerate() {
        let steps: Vec<usize> =
            prepared.train_eps.iter().filter(|&&e| demos.task_id[e] as usize == t).flat_map(|&e| episode_range(demos, e)).collect();
        if steps.is_empty() {
            continue;
        }
        let obs: Vec<f32> = steps.iter().flat_map(|&i| demos.obs[i * od..(i + 1) * od].iter().copied()).collect();
        let actions: Vec<f32> = steps.iter().flat_map(|&i| demos.actions[i * ad..(i + 1) * ad].iter().copied()).collect();
        sections.push((format!("demos/{name}/obs"), praxis_proto::weights::f32s_to_bytes(&obs)));
        sections.push((format!("demos/{name}/actions"), praxis_proto::weights::f32s_to_bytes(&actions)));
    }
    sections
}

/// `config.batch` training windows drawn with `rng`, as tensors, and the posterior noise.
fn training_batch(
    rows: Rows<'_>,
    train: &[(usize, usize)],
    horizon: usize,
    config: &PretrainConfig,
    rng: &mut Rng,
    device: &Device,
) -> (WindowBatch, Tensor<2>) {
    let picks: Vec<(usize, usize)> = (0..config.batch).map(|_| train[(rng.next_u64() % train.len() as u64) as usize]).collect();
    let batch = window_batch(rows, &picks, horizon, device);
    let eps: Vec<f32> = (0..batch.rows * config.latent_dim).map(|_| rng.normal() as f32).collect();
    let noise = tensor2(eps, batch.rows, config.latent_dim, device);
    (batch, noise)
}

/// One gradient step of the skill VAE and its prior on a batch of `windows` of `rows`
/// (the ELBO's reconstruction and β-weighted KL, plus the prior's NLL); returns the
/// stepped VAE and the batch's reconstruction MSE.
#[allow(clippy::too_many_arguments)]
fn vae_step(
    vae: SkillVae,
    optimizer: &mut ModuleOptimizer,
    rows: Rows<'_>,
    windows: &[(usize, usize)],
    config: &PretrainConfig,
    rng: &mut Rng,
    device: &Device,
) -> (SkillVae, Tensor<1>) {
    let h = config.horizon;
    let (batch, noise) = training_batch(rows, windows, h, config, rng, device);
    let (mse, kl, nll, _) = losses(&vae.view(), &batch, h, Some(noise));
    let loss = mse.clone() + kl * config.beta + nll;
    let grads = GradientsParams::from_grads(loss.backward(), &vae);
    (optimizer.step(config.learning_rate, vae, grads), mse)
}

/// One resolution's held-out errors, with the posterior mean (`bc_mse` left empty).
fn validate(
    vae: &VaeView<'_>,
    prepared: &Prepared,
    demos: &Demos<'_>,
    val: &[(usize, usize)],
    horizon: usize,
    mean_action: &[f64],
    device: &Device,
) -> SkillsValidation {
    let ad = demos.act_dim;
    let mut validation = SkillsValidation { segments: val.len() as u64, ..Default::default() };
    let mut val_rows = 0usize;
    for chunk in val.chunks(512) {
        let batch = window_batch(Rows::of_demos(prepared, demos), chunk, horizon, device);
        let (mse, kl, nll, _) = losses(vae, &batch, horizon, None);
        let rows = chunk.len();
        validation.reconstruction_mse += f64::from(mse.into_scalar::<f32>()) * rows as f64;
        validation.kl += f64::from(kl.into_scalar::<f32>()) * rows as f64;
        validation.prior_nll += f64::from(nll.into_scalar::<f32>()) * rows as f64;
        let actions = to_vec(batch.actions);
        validation.mean_action_mse +=
            actions.iter().enumerate().map(|(i, &a)| (f64::from(a) - mean_action[i % ad]).powi(2)).sum::<f64>() / (horizon * ad) as f64;
        val_rows += rows;
    }
    for value in [&mut validation.reconstruction_mse, &mut validation.kl, &mut validation.prior_nll, &mut validation.mean_action_mse] {
        *value /= val_rows as f64;
    }
    validation
}

/// [`validate`] on each task's held-out segments (`per_task` of the result), with the
/// measures of all of them as the rest.
#[allow(clippy::too_many_arguments)]
fn validate_per_task(
    vae: &VaeView<'_>,
    prepared: &Prepared,
    demos: &Demos<'_>,
    task_names: &[String],
    val: &[(usize, usize)],
    horizon: usize,
    mean_action: &[f64],
    device: &Device,
) -> SkillsValidation {
    let mut validation = validate(vae, prepared, demos, val, horizon, mean_action, device);
    for (index, task) in task_names.iter().enumerate() {
        let of_task: Vec<(usize, usize)> = val.iter().copied().filter(|&(_, e)| demos.task_id[e] as usize == index).collect();
        if of_task.is_empty() {
            continue;
        }
        let v = validate(vae, prepared, demos, &of_task, horizon, mean_action, device);
        let task_validation = TaskValidation {
            reconstruction_mse: v.reconstruction_mse,
            mean_action_mse: v.mean_action_mse,
            prior_nll: v.prior_nll,
            segments: v.segments,
        };
        validation.per_task.insert(task.clone(), task_validation);
    }
    validation
}

/// The meta of a skills file of these settings (one resolution: `horizons` empty).
fn skills_meta(demos: &Demos<'_>, task_names: &[String], dataset: &str, dataset_crc32: u32, config: &PretrainConfig) -> SkillsMeta {
    SkillsMeta {
        format: SKILLS_FORMAT.into(),
        dataset: dataset.into(),
        dataset_crc32,
        obs_dim: demos.obs_dim,
        act_dim: demos.act_dim,
        horizon: config.horizon,
        latent_dim: config.latent_dim,
        hidden: config.hidden,
        encoder_hidden: config.encoder_hidden,
        tasks: task_names.to_vec(),
        train_steps: config.steps,
        beta: config.beta,
        validation: SkillsValidation::default(),
        horizons: Vec::new(),
        resolutions: Vec::new(),
        skill_dagger_episodes: 0,
        bc_dagger_episodes: 0,
    }
}

/// Trains the skill VAE, the prior and one BC policy per task on `demos`; `progress` is
/// called with (phase, step, total, loss); a phase without steps of its own (the
/// expert's episodes) passes a total of 0 and a NaN loss.
pub fn pretrain(
    demos: &Demos<'_>,
    task_names: &[String],
    dataset: &str,
    dataset_crc32: u32,
    config: &PretrainConfig,
    mut expert: Option<&mut dyn BcExpert>,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<Pretrained, PretrainError> {
    let h = config.horizon;
    let prepared = Prepared::new(demos, task_names, config, &[h])?;
    let (train, val) = prepared.windows(demos, h)?;
    let (od, ad) = (demos.obs_dim, demos.act_dim);

    let device = Device::flex().autodiff();
    let _seeded = praxis_policy::nets::seed(&device, config.seed);
    let mut rng = Rng::new(config.seed);
    let mut vae = SkillVae::new(od, ad, config, &device);
    let mut optimizer: ModuleOptimizer = AdamConfig::new().init();
    for step in 0..config.steps {
        let mse;
        (vae, mse) = vae_step(vae, &mut optimizer, Rows::of_demos(&prepared, demos), &train, config, &mut rng, &device);
        if step % 25 == 0 || step + 1 == config.steps {
            progress("skills", step + 1, config.steps, f64::from(mse.into_scalar::<f32>()));
        }
    }

    // The tasks with training episodes, which the expert runs.
    let tasks: Vec<(usize, &str)> = task_names
        .iter()
        .enumerate()
        .filter(|&(t, _)| prepared.train_eps.iter().any(|&e| demos.task_id[e] as usize == t))
        .map(|(t, name)| (t, name.as_str()))
        .collect();
    let ran_expert = expert.is_some();
    if let Some(expert) = expert.as_deref_mut() {
        vae = skill_dagger(vae, &mut optimizer, &prepared, demos, &tasks, &train, config, expert, &device, progress)?;
    }

    // Validation on the held-out episodes, with the posterior mean.
    let inner = device.clone().inner();
    let valid = vae.valid();
    let mut validation = validate_per_task(&valid.view(), &prepared, demos, task_names, &val, h, &prepared.mean_action(demos), &inner);
    if let Some(expert) = expert.as_deref_mut()
        && config.bc_eval_episodes > 0
    {
        progress("skills as the policy: evaluation episodes", 0, 0, f64::NAN);
        validation.skill_success = skill_success(&valid, &prepared, demos, &tasks, config, expert, &inner)?;
    }
    let cloned = behaviour_cloning(demos, task_names, &prepared, config, &mut rng, &device, expert, progress)?;
    validation.bc_mse = cloned.mse;
    validation.bc_success = cloned.success;
    validation.bc_dagger_mse = cloned.dagger_mse;
    validation.bc_dagger_success = cloned.dagger_success;

    let mut meta = SkillsMeta { validation, ..skills_meta(demos, task_names, dataset, dataset_crc32, config) };
    // What the expert labelled, where one ran.
    if ran_expert {
        meta.skill_dagger_episodes = u64::from(config.skill_dagger_rounds) * config.skill_dagger_episodes as u64;
    }
    if !meta.validation.bc_dagger_mse.is_empty() {
        meta.bc_dagger_episodes = u64::from(config.dagger_rounds) * config.dagger_episodes as u64;
    }
    let mut ids = nets::ParamIds::new("vae");
    let encoder = ids.to_bytes(&SkillEncoder { encoder: vae.encoder.clone(), encoder_head: vae.encoder_head.clone() })?;
    let decoder = ids.to_bytes(&vae.decoder)?;
    let prior = ids.to_bytes(&vae.prior)?;
    let norm = prepared.normaliser.to_bytes();
    let mut sections: Vec<(&str, &[u8])> = vec![("encoder", &encoder), ("decoder", &decoder), ("prior", &prior), ("obs_norm", &norm)];
    let demo = demo_sections(demos, task_names, &prepared);
    for (name, bytes) in cloned.sections.iter().chain(&demo) {
        sections.push((name, bytes));
    }
    let file = SkillsFile::encode(&meta, &sections);
    Ok(Pretrained { meta, file })
}

/// Multi-resolution pretraining (`praxis pretrain --horizons`): the L skill VAEs of
/// [`MultiSkillVae`] trained in one pass on the sum of their losses (the paper's
/// L = Σ_l L^l, Eq. 3, with each resolution's windows drawn separately), their priors, and
/// the BC policies. `horizons` ascending, at least two; `config.horizon` is ignored (the
/// file's `horizon` is the longest). The validation is reported per resolution against
/// the mean-action baseline (the paper's Fig. 9 compares reconstruction across resolutions).
#[allow(clippy::too_many_arguments)]
pub fn pretrain_multires(
    demos: &Demos<'_>,
    task_names: &[String],
    dataset: &str,
    dataset_crc32: u32,
    config: &PretrainConfig,
    horizons: &[usize],
    expert: Option<&mut dyn BcExpert>,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<Pretrained, PretrainError> {
    if horizons.len() < 2 || horizons.len() > 8 || !horizons.windows(2).all(|w| w[0] < w[1]) {
        return Err(PretrainError::Settings(format!("horizons {horizons:?}: must be 2 to 8 ascending horizons")));
    }
    if config.skill_dagger_rounds != 0 {
        // The skills' DAgger relabels one decoder's rollouts; a multi-resolution file has
        // one per horizon, and which one should drive the expert's states is not defined.
        return Err(PretrainError::Settings(format!(
            "skill_dagger_rounds {}: the skills' DAgger is for single-horizon skills; use 0 with multiple horizons",
            config.skill_dagger_rounds
        )));
    }
    let prepared = Prepared::new(demos, task_names, config, horizons)?;
    let windows = horizons.iter().map(|&h| prepared.windows(demos, h)).collect::<Result<Vec<_>, _>>()?;
    let (od, ad) = (demos.obs_dim, demos.act_dim);

    let device = Device::flex().autodiff();
    let _seeded = praxis_policy::nets::seed(&device, config.seed);
    let mut rng = Rng::new(config.seed);
    let mut vae = MultiSkillVae::new(od, ad, horizons.len(), config, &device);
    let mut optimizer = AdamConfig::new().init();
    for step in 0..config.steps {
        let mut total: Option<Tensor<1>> = None;
        let mut mse_sum = 0.0;
        for (l, (&h, (train, _))) in horizons.iter().zip(&windows).enumerate() {
            let (batch, noise) = training_batch(Rows::of_demos(&prepared, demos), train, h, config, &mut rng, &device);
            let (mse, kl, nll, _) = losses(&vae.view(l), &batch, h, Some(noise));
            mse_sum += f64::from(mse.clone().into_scalar::<f32>());
            let elbo = mse + kl * config.beta + nll;
            total = Some(match total {
                Some(sum) => sum + elbo,
                None => elbo,
            });
        }
        let grads = GradientsParams::from_grads(total.expect("at least two resolutions").backward(), &vae);
        vae = optimizer.step(config.learning_rate, vae, grads);
        if step % 25 == 0 || step + 1 == config.steps {
            progress("skills", step + 1, config.steps, mse_sum / horizons.len() as f64);
        }
    }

    let inner = device.clone().inner();
    let valid = vae.valid();
    let mean_action = prepared.mean_action(demos);
    let resolutions: Vec<SkillsValidation> = horizons
        .iter()
        .zip(&windows)
        .enumerate()
        .map(|(l, (&h, (_, val)))| validate_per_task(&valid.view(l), &prepared, demos, task_names, val, h, &mean_action, &inner))
        .collect();
    let cloned = behaviour_cloning(demos, task_names, &prepared, config, &mut rng, &device, expert, progress)?;
    // The summary: the mean over resolutions, and every held-out segment.
    let mean = |f: fn(&SkillsValidation) -> f64| resolutions.iter().map(f).sum::<f64>() / resolutions.len() as f64;
    let validation = SkillsValidation {
        reconstruction_mse: mean(|v| v.reconstruction_mse),
        mean_action_mse: mean(|v| v.mean_action_mse),
        kl: mean(|v| v.kl),
        prior_nll: mean(|v| v.prior_nll),
        bc_mse: cloned.mse,
        bc_success: cloned.success,
        bc_dagger_mse: cloned.dagger_mse,
        bc_dagger_success: cloned.dagger_success,
        skill_success: BTreeMap::new(),
        segments: resolutions.iter().map(|v| v.segments).sum(),
        per_task: BTreeMap::new(),
    };
    let longest = *horizons.last().expect("at least two resolutions");
    let bc_dagger_episodes =
        if validation.bc_dagger_mse.is_empty() { 0 } else { u64::from(config.dagger_rounds) * config.dagger_episodes as u64 };
    let meta = SkillsMeta {
        validation,
        horizons: horizons.to_vec(),
        resolutions,
        bc_dagger_episodes,
        ..skills_meta(demos, task_names, dataset, dataset_crc32, &PretrainConfig { horizon: longest, ..config.clone() })
    };
    let mut ids = nets::ParamIds::new("vae");
    let mut owned: Vec<(String, Vec<u8>)> = vec![(
        "encoder".into(),
        ids.to_bytes(&MultiSkillEncoder { encoder: vae.encoder.clone(), encoder_heads: vae.encoder_heads.clone() })?,
    )];
    for (l, _) in horizons.iter().enumerate() {
        let (decoder, prior) = meta.sections_of(l);
        owned.push((decoder, ids.to_bytes(&vae.decoder(l))?));
        owned.push((prior, ids.to_bytes(&vae.priors[l])?));
    }
    owned.push(("obs_norm".into(), prepared.normaliser.to_bytes()));
    owned.extend(cloned.sections);
    owned.extend(demo_sections(demos, task_names, &prepared));
    let sections: Vec<(&str, &[u8])> = owned.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    let file = SkillsFile::encode(&meta, &sections);
    Ok(Pretrained { meta, file })
}

#[cfg(test)]
mod tests;
