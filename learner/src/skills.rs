//! Skill extraction (ALGORITHMS.md §1): a skill VAE over H-step demonstration segments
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

use crate::math::HALF_LN_2PI;
use crate::nets::{self, GaussianPolicy, Mlp, NetError, gaussian_log_prob_entropy, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::rng::Rng;
use praxis_policy::math;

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
    /// DAgger rounds for the skills, where an expert is given (see [`skill_dagger`]): each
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

/// The skill VAE and the prior, trained together (the prior sees only detached samples).
#[derive(Module, Debug)]
pub struct SkillVae {
    pub encoder: Lstm,
    /// `[encoder_hidden]` → `[2 · latent]` (mean, log σ).
    pub encoder_head: Linear,
    /// concat(s, z) → a, tanh on the output.
    pub decoder: Mlp,
    /// p(z | s_0): a Gaussian over z with state-independent log σ, the shape of π_h.
    pub prior: GaussianPolicy,
}

impl SkillVae {
    pub fn new(obs_dim: usize, act_dim: usize, config: &PretrainConfig, device: &Device) -> Self {
        Self {
            encoder: LstmConfig::new(obs_dim + act_dim, config.encoder_hidden, true).init(device),
            encoder_head: LinearConfig::new(config.encoder_hidden, 2 * config.latent_dim).init(device),
            decoder: Mlp::new(obs_dim + config.latent_dim, config.hidden, act_dim, 1.0, device),
            prior: GaussianPolicy::new(obs_dim, config.latent_dim, config.hidden, device),
        }
    }

    /// Posterior mean and log σ of segments.
    ///
    /// # Shapes
    /// `segments`: `[batch, H, obs_dim + act_dim]` → (`[batch, latent]`, `[batch, latent]`)
    pub fn posterior(&self, segments: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        posterior(&self.encoder, &self.encoder_head, segments)
    }

    fn view(&self) -> VaeView<'_> {
        VaeView { encoder: &self.encoder, head: &self.encoder_head, decoder: Decoder::Whole(&self.decoder), prior: &self.prior }
    }
}

/// The posterior of an LSTM encoder and its last layer (see [`SkillVae::posterior`]).
fn posterior(encoder: &Lstm, head: &Linear, segments: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
    let (_, state) = encoder.forward(segments, None);
    let out = head.forward(state.hidden);
    let latent = out.dims()[1] / 2;
    let mean = out.clone().narrow(1, 0, latent);
    let log_std = out.narrow(1, latent, latent).clamp(-10.0, 2.0);
    (mean, log_std)
}

/// L skill VAEs, one per horizon, trained in one pass (ALGORITHMS.md §5; the
/// multi-resolution paper §3.2): every layer is shared but the last encoder layer and the
/// first decoder layer, so resolution l's VAE is the LSTM `encoder` with `encoder_heads[l]`
/// and the decoder `decoder_out ∘ tanh ∘ decoder_mid ∘ tanh ∘ decoder_firsts[l]` — the
/// shape of [`SkillVae`]'s. Each resolution has its own prior p_l(z | s_0).
#[derive(Module, Debug)]
pub struct MultiSkillVae {
    pub encoder: Lstm,
    pub encoder_heads: Vec<Linear>,
    pub decoder_firsts: Vec<Linear>,
    pub decoder_mid: Linear,
    pub decoder_out: Linear,
    pub priors: Vec<GaussianPolicy>,
}

impl MultiSkillVae {
    pub fn new(obs_dim: usize, act_dim: usize, resolutions: usize, config: &PretrainConfig, device: &Device) -> Self {
        let encoder = LstmConfig::new(obs_dim + act_dim, config.encoder_hidden, true).init(device);
        let encoder_heads =
            (0..resolutions).map(|_| LinearConfig::new(config.encoder_hidden, 2 * config.latent_dim).init(device)).collect();
        let mut decoders: Vec<Mlp> =
            (0..resolutions).map(|_| Mlp::new(obs_dim + config.latent_dim, config.hidden, act_dim, 1.0, device)).collect();
        let first = decoders.remove(0);
        let decoder_firsts = std::iter::once(first.l1).chain(decoders.into_iter().map(|d| d.l1)).collect();
        let priors = (0..resolutions).map(|_| GaussianPolicy::new(obs_dim, config.latent_dim, config.hidden, device)).collect();
        Self { encoder, encoder_heads, decoder_firsts, decoder_mid: first.l2, decoder_out: first.out, priors }
    }

    /// Resolution `l`'s decoder as a one-resolution decoder (its shared layers copied).
    pub fn decoder(&self, l: usize) -> Mlp {
        Mlp { l1: self.decoder_firsts[l].clone(), l2: self.decoder_mid.clone(), out: self.decoder_out.clone() }
    }

    fn view(&self, l: usize) -> VaeView<'_> {
        VaeView {
            encoder: &self.encoder,
            head: &self.encoder_heads[l],
            decoder: Decoder::Shared { first: &self.decoder_firsts[l], mid: &self.decoder_mid, out: &self.decoder_out },
            prior: &self.priors[l],
        }
    }
}

/// The encoder of a multi-resolution file (`encoder` section): the shared LSTM and one
/// last layer per horizon.
#[derive(Module, Debug)]
pub struct MultiSkillEncoder {
    pub encoder: Lstm,
    pub encoder_heads: Vec<Linear>,
}

/// A decoder, whole or as shared layers behind a resolution's own first layer.
enum Decoder<'a> {
    Whole(&'a Mlp),
    Shared { first: &'a Linear, mid: &'a Linear, out: &'a Linear },
}

impl Decoder<'_> {
    /// a = tanh(decoder(s, z)), as [`decode`].
    fn decode(&self, obs_z: Tensor<2>) -> Tensor<2> {
        match self {
            Decoder::Whole(mlp) => decode(mlp, obs_z),
            Decoder::Shared { first, mid, out } => nets::tanh(out.forward(nets::tanh(mid.forward(nets::tanh(first.forward(obs_z)))))),
        }
    }
}

/// One resolution's VAE: what [`losses`] needs.
struct VaeView<'a> {
    encoder: &'a Lstm,
    head: &'a Linear,
    decoder: Decoder<'a>,
    prior: &'a GaussianPolicy,
}

pub use praxis_policy::hier::decode;

/// H-step windows of the demonstrations: (first step, episode index) of every window that
/// fits inside its episode.
fn windows(demos: &Demos<'_>, horizon: usize, episodes: &[usize]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for &episode in episodes {
        let start = if episode == 0 { 0 } else { demos.episode_ends[episode - 1] as usize };
        let end = demos.episode_ends[episode] as usize;
        if end - start >= horizon {
            out.extend((start..=end - horizon).map(|first| (first, episode)));
        }
    }
    out
}

/// Checks the arrays' shapes; every problem names the array.
fn check(demos: &Demos<'_>, task_names: &[String]) -> Result<usize, String> {
    if demos.obs_dim == 0 || demos.act_dim == 0 {
        return Err("obs_dim and act_dim must be positive".into());
    }
    if !demos.obs.len().is_multiple_of(demos.obs_dim) {
        return Err(format!("obs: {} values is not a multiple of obs_dim {}", demos.obs.len(), demos.obs_dim));
    }
    let steps = demos.obs.len() / demos.obs_dim;
    if demos.actions.len() != steps * demos.act_dim {
        return Err(format!("actions: {} values, expected {steps} × {}", demos.actions.len(), demos.act_dim));
    }
    if demos.episode_ends.len() != demos.task_id.len() || demos.episode_ends.is_empty() {
        return Err(format!(
            "episode_ends ({}) and task_id ({}) must be non-empty and of one length",
            demos.episode_ends.len(),
            demos.task_id.len()
        ));
    }
    let mut previous = 0i64;
    for (i, &end) in demos.episode_ends.iter().enumerate() {
        if end <= previous || end as usize > steps {
            return Err(format!("episode_ends[{i}] = {end}: must increase and stay within {steps} steps"));
        }
        previous = end;
    }
    if let Some((i, id)) = demos.task_id.iter().enumerate().find(|&(_, &id)| id < 0 || id as usize >= task_names.len()) {
        return Err(format!("task_id[{i}] = {id}: not an index into {} task names", task_names.len()));
    }
    if let Some(i) = demos.obs.iter().chain(demos.actions).position(|v| !v.is_finite()) {
        return Err(format!("non-finite value at flat index {i} of obs/actions"));
    }
    Ok(steps)
}

/// A batch of windows as tensors: encoder input `[b, H, obs+act]` (normalised obs),
/// decoder observations `[b·H, obs]` and target actions `[b·H, act]`, first obs `[b, obs]`.
struct WindowBatch {
    segments: Tensor<3>,
    obs: Tensor<2>,
    actions: Tensor<2>,
    first_obs: Tensor<2>,
    rows: usize,
}

/// Step rows windows are cut from: normalised observations `[steps, od]` and actions
/// `[steps, ad]` (the demonstrations', and the skills' DAgger data after them).
#[derive(Debug, Clone, Copy)]
struct Rows<'a> {
    obs: &'a [f32],
    actions: &'a [f32],
    od: usize,
    ad: usize,
}

impl<'a> Rows<'a> {
    fn of_demos(prepared: &'a Prepared, demos: &Demos<'a>) -> Self {
        Self { obs: &prepared.norm_obs, actions: demos.actions, od: demos.obs_dim, ad: demos.act_dim }
    }
}

fn window_batch(rows: Rows<'_>, picks: &[(usize, usize)], horizon: usize, device: &Device) -> WindowBatch {
    let (od, ad, norm_obs) = (rows.od, rows.ad, rows.obs);
    let b = picks.len();
    let mut segments = Vec::with_capacity(b * horizon * (od + ad));
    let mut obs = Vec::with_capacity(b * horizon * od);
    let mut actions = Vec::with_capacity(b * horizon * ad);
    let mut first_obs = Vec::with_capacity(b * od);
    for &(first, _) in picks {
        first_obs.extend_from_slice(&norm_obs[first * od..(first + 1) * od]);
        for t in first..first + horizon {
            let o = &norm_obs[t * od..(t + 1) * od];
            let a = &rows.actions[t * ad..(t + 1) * ad];
            segments.extend_from_slice(o);
            segments.extend_from_slice(a);
            obs.extend_from_slice(o);
            actions.extend_from_slice(a);
        }
    }
    WindowBatch {
        segments: Tensor::from_data(burn::tensor::TensorData::new(segments, [b, horizon, od + ad]), device),
        obs: tensor2(obs, b * horizon, od, device),
        actions: tensor2(actions, b * horizon, ad, device),
        first_obs: tensor2(first_obs, b, od, device),
        rows: b,
    }
}

/// Repeats each row of `z` `[b, n]` H times → `[b·H, n]`, matching the window layout.
fn repeat_rows(z: Tensor<2>, horizon: usize) -> Tensor<2> {
    let [b, n] = z.dims();
    z.unsqueeze_dim::<3>(1).expand([b, horizon, n]).reshape([b * horizon, n])
}

/// The per-batch losses: (reconstruction MSE, KL per segment, prior NLL per segment), and
/// the decoded actions.
fn losses(
    vae: &VaeView<'_>,
    batch: &WindowBatch,
    horizon: usize,
    noise: Option<Tensor<2>>,
) -> (Tensor<1>, Tensor<1>, Tensor<1>, Tensor<2>) {
    let (mean, log_std) = posterior(vae.encoder, vae.head, batch.segments.clone());
    let z = match noise {
        Some(eps) => mean.clone() + log_std.clone().exp() * eps,
        None => mean.clone(),
    };
    let predicted = vae.decoder.decode(Tensor::cat(vec![batch.obs.clone(), repeat_rows(z.clone(), horizon)], 1));
    let mse = (predicted.clone() - batch.actions.clone()).square().mean();
    let kl = ((log_std.clone() * 2.0).exp() + mean.square() - 1.0 - log_std * 2.0).sum_dim(1).mean() * 0.5;
    let prior_mean = vae.prior.mean.forward(batch.first_obs.clone());
    let (log_prob, _) = gaussian_log_prob_entropy(prior_mean, vae.prior.log_std.val(), z.detach());
    let nll = log_prob.mean().neg();
    (mse, kl.reshape([1]), nll, predicted)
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
    fn new(demos: &Demos<'_>, task_names: &[String], config: &PretrainConfig, horizons: &[usize]) -> Result<Self, String> {
        let steps = check(demos, task_names)?;
        let od = demos.obs_dim;
        if horizons.contains(&0) || config.latent_dim == 0 || config.batch == 0 || config.holdout_every < 2 {
            return Err(format!("pretrain settings out of range: {config:?}"));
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
    fn windows(&self, demos: &Demos<'_>, horizon: usize) -> Result<(Windows, Windows), String> {
        let train = windows(demos, horizon, &self.train_eps);
        let val = windows(demos, horizon, &self.val_eps);
        if train.is_empty() || val.is_empty() {
            return Err(format!(
                "{} episodes give no {horizon}-step windows for training and validation; record more episodes",
                demos.episode_ends.len()
            ));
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

/// An expert that can run a task's source episodes and label the states a policy visits
/// there, for DAgger (`praxis pretrain`'s is the scripted demonstration controller, joined
/// in the CLI: the learner does not depend on the actor).
pub trait BcExpert {
    /// Runs `episodes` source episodes of task `task` (an index into the dataset's task
    /// table), seeded by `seed`, in which each step executes, with probability `beta`, the
    /// expert's own action and otherwise `policy`'s (raw observations `[n, obs_dim]` and
    /// where each row comes from → actions `[n, act_dim]`). Returns the visited raw
    /// observations with the expert's labels and their episodes, and how many episodes
    /// succeeded.
    fn rollouts(
        &mut self,
        task: usize,
        episodes: usize,
        beta: f64,
        seed: u64,
        policy: &mut RolloutPolicy<'_>,
    ) -> Result<ExpertRollouts, String>;
}

/// Where each row of a batch [`BcExpert::rollouts`] hands its policy comes from.
pub use praxis_policy::expert::{RolloutPolicy, RowOf};

/// What [`BcExpert::rollouts`] returns: the visited raw observations `[steps, obs_dim]`,
/// the expert's labels `[steps, act_dim]`, the episodes and the successes.
pub use praxis_policy::expert::Labelled as ExpertRollouts;

/// The random stream of DAgger's episode seeds.
const DAGGER_STREAM: u64 = 0x4441_4747;

/// The seed of the expert's episodes for `task` in DAgger round `round` of `stream`
/// ([`EVALUATION`]: the evaluation after the rounds).
fn episodes_seed(config: &PretrainConfig, stream: u64, task: usize, round: u32) -> u64 {
    Rng::stream(config.seed, stream, (task as u64) << 32 | u64::from(round)).next_u64()
}

/// The "round" of the evaluation episodes in [`episodes_seed`].
const EVALUATION: u32 = u32::MAX;

/// What [`behaviour_cloning`] makes: the `bc/<task>` sections, each one's held-out action
/// MSE and, where an expert ran, its success rate on fresh source episodes.
struct Cloned {
    sections: Vec<(String, Vec<u8>)>,
    mse: BTreeMap<String, f64>,
    success: BTreeMap<String, f64>,
}

/// Behaviour cloning per task (maximum likelihood of a Gaussian policy), for `ppo_bc`:
/// `config.bc_steps` steps on the demonstrations, then, with an `expert`,
/// `config.dagger_rounds` rounds of DAgger (Ross, Gordon & Bagnell 2011) and an evaluation.
/// The demonstrations' controllers are phase machines whose phase the observation does not
/// show, so a policy cloned from them alone drifts into states they never visited and
/// succeeds in 0–25 % of episodes; DAgger adds exactly those states, labelled.
#[allow(clippy::too_many_arguments)]
fn behaviour_cloning(
    demos: &Demos<'_>,
    task_names: &[String],
    prepared: &Prepared,
    config: &PretrainConfig,
    rng: &mut Rng,
    device: &Device,
    mut expert: Option<&mut dyn BcExpert>,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<Cloned, String> {
    let (od, ad) = (demos.obs_dim, demos.act_dim);
    let inner = device.clone().inner();
    let norm_obs = &prepared.norm_obs;
    let mut cloned = Cloned { sections: Vec::new(), mse: BTreeMap::new(), success: BTreeMap::new() };
    let rounds = if expert.is_some() { config.dagger_rounds } else { 0 };
    for (task_index, task) in task_names.iter().enumerate() {
        let of_task = |e: &usize| demos.task_id[*e] as usize == task_index;
        let episode_steps = |eps: Vec<usize>| -> Vec<usize> { eps.into_iter().flat_map(|e| episode_range(demos, e)).collect() };
        let train_t = episode_steps(prepared.train_eps.iter().copied().filter(of_task).collect());
        let val_t = episode_steps(prepared.val_eps.iter().copied().filter(of_task).collect());
        if train_t.is_empty() {
            continue;
        }
        // The training rows (normalised observations, actions), which DAgger extends.
        let mut obs_rows = math::gather_rows(norm_obs, od, &train_t);
        let mut act_rows = math::gather_rows(demos.actions, ad, &train_t);
        let mut policy = GaussianPolicy::new(od, ad, BC_HIDDEN, device);
        let mut optimizer = AdamConfig::new().init();
        let total = config.bc_steps + u64::from(rounds) * config.dagger_steps;
        let mut done = 0;
        let mut rows = Vec::with_capacity(256);
        let mut fit = |policy: GaussianPolicy, obs_rows: &[f32], act_rows: &[f32], steps: u64, rng: &mut Rng| {
            let mut policy = policy;
            let n = (obs_rows.len() / od) as u64;
            for _ in 0..steps {
                rows.clear();
                for _ in 0..256 {
                    rows.push((rng.next_u64() % n) as usize);
                }
                let obs = tensor2(math::gather_rows(obs_rows, od, &rows), rows.len(), od, device);
                let act = tensor2(math::gather_rows(act_rows, ad, &rows), rows.len(), ad, device);
                let (log_prob, _) = policy.log_prob_and_entropy(obs, act);
                let loss = log_prob.mean().neg();
                let grads = GradientsParams::from_grads(loss.backward(), &policy);
                policy = optimizer.step(config.learning_rate, policy, grads);
                if done % 50 == 0 || done + 1 == total {
                    progress(&format!("bc {task}"), done + 1, total, f64::from(loss.into_scalar::<f32>()));
                }
                done += 1;
            }
            policy
        };
        policy = fit(policy, &obs_rows, &act_rows, config.bc_steps, rng);
        // The policy's mean action for raw observations, as the actors would compute it.
        let inner = &inner;
        let mean_action = |policy: &GaussianPolicy| {
            let valid = policy.valid();
            move |raw: &[f32], _: &[RowOf]| -> Vec<f32> {
                let mut obs = raw.to_vec();
                prepared.normaliser.apply(&mut obs);
                to_vec(valid.mean.forward(tensor2(obs, raw.len() / od, od, inner)))
            }
        };
        if let Some(expert) = expert.as_deref_mut() {
            for round in 1..=rounds {
                let seed = episodes_seed(config, DAGGER_STREAM, task_index, round);
                let beta = config.dagger_beta.powi(round as i32);
                let visited = expert.rollouts(task_index, config.dagger_episodes, beta, seed, &mut mean_action(&policy))?;
                check_rollouts(&visited, od, ad).map_err(|e| format!("bc {task}, DAgger round {round}: {e}"))?;
                let mut obs = visited.obs;
                prepared.normaliser.apply(&mut obs);
                obs_rows.extend_from_slice(&obs);
                act_rows.extend_from_slice(&visited.labels);
                policy = fit(policy, &obs_rows, &act_rows, config.dagger_steps, rng);
            }
            if config.bc_eval_episodes > 0 {
                let seed = episodes_seed(config, DAGGER_STREAM, task_index, EVALUATION);
                let eval = expert.rollouts(task_index, config.bc_eval_episodes, 0.0, seed, &mut mean_action(&policy))?;
                check_rollouts(&eval, od, ad).map_err(|e| format!("bc {task}, evaluation: {e}"))?;
                cloned.success.insert(task.clone(), eval.successes as f64 / eval.episodes.max(1) as f64);
            }
        }
        let eval_rows = if val_t.is_empty() { &train_t } else { &val_t };
        let obs = tensor2(math::gather_rows(norm_obs, od, eval_rows), eval_rows.len(), od, inner);
        let act = tensor2(math::gather_rows(demos.actions, ad, eval_rows), eval_rows.len(), ad, inner);
        let mse = f64::from((policy.valid().mean.forward(obs) - act).square().mean().into_scalar::<f32>());
        cloned.mse.insert(task.clone(), mse);
        cloned.sections.push((format!("bc/{task}"), nets::to_bytes(&policy).map_err(|e| e.to_string())?));
    }
    Ok(cloned)
}

/// An expert's rollouts are whole rows of finite numbers.
fn check_rollouts(visited: &ExpertRollouts, od: usize, ad: usize) -> Result<(), String> {
    let steps = visited.obs.len() / od;
    if !visited.obs.len().is_multiple_of(od) || visited.labels.len() != steps * ad {
        return Err(format!("{} observation and {} label values are not rows of {od} and {ad}", visited.obs.len(), visited.labels.len()));
    }
    if let Some(v) = visited.obs.iter().chain(&visited.labels).find(|v| !v.is_finite()) {
        return Err(format!("a non-finite value {v} among the visited states and labels"));
    }
    if visited.episode_of_row.len() != steps {
        return Err(format!("{} episode indices for {steps} visited states", visited.episode_of_row.len()));
    }
    if let Some(e) = visited.episode_of_row.iter().find(|&&e| e as usize >= visited.episodes) {
        return Err(format!("episode index {e} of {} episodes", visited.episodes));
    }
    if visited.successes > visited.episodes {
        return Err(format!("{} successes of {} episodes", visited.successes, visited.episodes));
    }
    Ok(())
}

/// The random stream of the skills' DAgger: its episode seeds, its z draws and its
/// training batches. It is not the main stream, so the BC sections trained after it are
/// the same with or without it.
const SKILL_DAGGER_STREAM: u64 = 0x534b_4447;

/// The skills as a policy for [`BcExpert::rollouts`], as a skill-based run starts with
/// them: every H steps of an episode z ~ p(z | s) (the prior, which π_h starts as), and
/// each step the decoder's action a = π_off(s, z). Observations are normalised with the
/// dataset's statistics; `rng` draws z.
fn skill_policy<'a>(
    vae: &'a SkillVae,
    normaliser: &'a ObsNormaliser,
    horizon: usize,
    rng: &'a mut Rng,
    device: &'a Device,
) -> impl FnMut(&[f32], &[RowOf]) -> Vec<f32> + 'a {
    let od = normaliser.dim();
    let latent = vae.prior.log_std.val().dims()[0];
    let log_std = to_vec(vae.prior.log_std.val());
    let mut z_of: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
    move |raw: &[f32], rows: &[RowOf]| {
        let n = rows.len();
        let mut obs = raw.to_vec();
        normaliser.apply(&mut obs);
        let choose: Vec<usize> = (0..n).filter(|&k| rows[k].step.is_multiple_of(horizon) || !z_of.contains_key(&rows[k].episode)).collect();
        if !choose.is_empty() {
            let mean = to_vec(vae.prior.mean.forward(tensor2(math::gather_rows(&obs, od, &choose), choose.len(), od, device)));
            for (i, &k) in choose.iter().enumerate() {
                let z = (0..latent).map(|d| mean[i * latent + d] + log_std[d].exp() * rng.normal() as f32).collect();
                z_of.insert(rows[k].episode, z);
            }
        }
        let mut obs_z = Vec::with_capacity(n * (od + latent));
        for (k, row) in rows.iter().enumerate() {
            obs_z.extend_from_slice(&obs[k * od..(k + 1) * od]);
            obs_z.extend_from_slice(&z_of[&row.episode]);
        }
        to_vec(decode(&vae.decoder, tensor2(obs_z, n, od + latent, device)))
    }
}

/// Appends the visited states of `visited` (raw, normalised here) with the expert's labels
/// to `rows`, one episode after another, and the first step of each of their H-step windows
/// to `windows` (episode `usize::MAX`: not a demonstration).
fn append_windows(
    visited: &ExpertRollouts,
    normaliser: &ObsNormaliser,
    horizon: usize,
    obs_rows: &mut Vec<f32>,
    act_rows: &mut Vec<f32>,
    windows: &mut Windows,
) {
    // `check_rollouts` has checked that the labels are whole rows of the action size.
    let (od, ad) = (normaliser.dim(), visited.labels.len() / visited.episode_of_row.len().max(1));
    let mut order: Vec<usize> = (0..visited.episode_of_row.len()).collect();
    // Stable: each episode's rows stay in step order.
    order.sort_by_key(|&r| visited.episode_of_row[r]);
    for episode in order.chunk_by(|&a, &b| visited.episode_of_row[a] == visited.episode_of_row[b]) {
        let base = obs_rows.len() / od;
        let mut obs = math::gather_rows(&visited.obs, od, episode);
        normaliser.apply(&mut obs);
        obs_rows.extend_from_slice(&obs);
        act_rows.extend_from_slice(&math::gather_rows(&visited.labels, ad, episode));
        if episode.len() >= horizon {
            windows.extend((base..=base + episode.len() - horizon).map(|first| (first, usize::MAX)));
        }
    }
}

/// DAgger for the skills (issue 15; the DSR paper's skills see the demonstrations only).
/// The decoder is closed-loop and the prior is what π_h starts as, so a skill-based run
/// begins by driving them into states no demonstration holds, where neither has data —
/// the failure DAgger fixes for the BC policies. `config.skill_dagger_rounds` rounds: the
/// skills drive `config.skill_dagger_episodes` source episodes per task (round r executes
/// the expert's own action with probability `dagger_beta`^r), the expert labels every
/// visited state, the episodes' H-step windows (visited states, the expert's labels) join
/// the training windows, and the VAE and the prior train `config.skill_dagger_steps` more
/// steps on all of them. The encoder then reads what the expert meant to do from there,
/// the decoder learns to do it, and the prior learns which skill the expert would pick.
/// Returns the trained VAE.
#[allow(clippy::too_many_arguments)]
fn skill_dagger(
    mut vae: SkillVae,
    optimizer: &mut ModuleOptimizer,
    prepared: &Prepared,
    demos: &Demos<'_>,
    tasks: &[(usize, &str)],
    train: &[(usize, usize)],
    config: &PretrainConfig,
    expert: &mut dyn BcExpert,
    device: &Device,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<SkillVae, String> {
    let (od, ad, h) = (demos.obs_dim, demos.act_dim, config.horizon);
    let inner = device.clone().inner();
    let mut obs_rows = prepared.norm_obs.clone();
    let mut act_rows = demos.actions.to_vec();
    let mut windows: Windows = train.to_vec();
    let mut rng = Rng::stream(config.seed, SKILL_DAGGER_STREAM, 0);
    let total = u64::from(config.skill_dagger_rounds) * config.skill_dagger_steps;
    let mut done = 0;
    for round in 1..=config.skill_dagger_rounds {
        let beta = config.dagger_beta.powi(round as i32);
        let valid = vae.valid();
        for &(task, name) in tasks {
            let seed = episodes_seed(config, SKILL_DAGGER_STREAM, task, round);
            let mut policy = skill_policy(&valid, &prepared.normaliser, h, &mut rng, &inner);
            let visited = expert.rollouts(task, config.skill_dagger_episodes, beta, seed, &mut policy)?;
            check_rollouts(&visited, od, ad).map_err(|e| format!("skills {name}, DAgger round {round}: {e}"))?;
            append_windows(&visited, &prepared.normaliser, h, &mut obs_rows, &mut act_rows, &mut windows);
        }
        let rows = Rows { obs: &obs_rows, actions: &act_rows, od, ad };
        for _ in 0..config.skill_dagger_steps {
            let mse;
            (vae, mse) = vae_step(vae, optimizer, rows, &windows, config, &mut rng, device);
            if done % 25 == 0 || done + 1 == total {
                progress("skills DAgger", done + 1, total, f64::from(mse.into_scalar::<f32>()));
            }
            done += 1;
        }
    }
    Ok(vae)
}

/// Each of `tasks`' success rate with the skills as the policy ([`skill_policy`]) on
/// `config.bc_eval_episodes` fresh source episodes: where a skill-based run starts.
fn skill_success(
    vae: &SkillVae,
    prepared: &Prepared,
    demos: &Demos<'_>,
    tasks: &[(usize, &str)],
    config: &PretrainConfig,
    expert: &mut dyn BcExpert,
    device: &Device,
) -> Result<BTreeMap<String, f64>, String> {
    let mut rng = Rng::stream(config.seed, SKILL_DAGGER_STREAM, 1);
    let mut success = BTreeMap::new();
    for &(task, name) in tasks {
        let seed = episodes_seed(config, SKILL_DAGGER_STREAM, task, EVALUATION);
        let mut policy = skill_policy(vae, &prepared.normaliser, config.horizon, &mut rng, device);
        let eval = expert.rollouts(task, config.bc_eval_episodes, 0.0, seed, &mut policy)?;
        check_rollouts(&eval, demos.obs_dim, demos.act_dim).map_err(|e| format!("skills {name}, evaluation: {e}"))?;
        success.insert(name.to_string(), eval.successes as f64 / eval.episodes.max(1) as f64);
    }
    Ok(success)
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
    }
}

/// Trains the skill VAE, the prior and one BC policy per task on `demos`; `progress` is
/// called with (phase, step, total, loss).
pub fn pretrain(
    demos: &Demos<'_>,
    task_names: &[String],
    dataset: &str,
    dataset_crc32: u32,
    config: &PretrainConfig,
    mut expert: Option<&mut dyn BcExpert>,
    progress: &mut dyn FnMut(&str, u64, u64, f64),
) -> Result<Pretrained, String> {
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
        validation.skill_success = skill_success(&valid, &prepared, demos, &tasks, config, expert, &inner)?;
    }
    let cloned = behaviour_cloning(demos, task_names, &prepared, config, &mut rng, &device, expert, progress)?;
    validation.bc_mse = cloned.mse;
    validation.bc_success = cloned.success;

    let meta = SkillsMeta { validation, ..skills_meta(demos, task_names, dataset, dataset_crc32, config) };
    let net = |e: NetError| e.to_string();
    let encoder = nets::to_bytes(&SkillEncoder { encoder: vae.encoder.clone(), encoder_head: vae.encoder_head.clone() }).map_err(net)?;
    let decoder = nets::to_bytes(&vae.decoder).map_err(net)?;
    let prior = nets::to_bytes(&vae.prior).map_err(net)?;
    let norm = prepared.normaliser.to_bytes();
    let mut sections: Vec<(&str, &[u8])> = vec![("encoder", &encoder), ("decoder", &decoder), ("prior", &prior), ("obs_norm", &norm)];
    for (name, bytes) in &cloned.sections {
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
) -> Result<Pretrained, String> {
    if horizons.len() < 2 || horizons.len() > 8 || !horizons.windows(2).all(|w| w[0] < w[1]) {
        return Err(format!("horizons {horizons:?}: must be 2 to 8 ascending horizons"));
    }
    if config.skill_dagger_rounds != 0 {
        // The skills' DAgger relabels one decoder's rollouts; a multi-resolution file has
        // one per horizon, and which one should drive the expert's states is not defined.
        return Err(format!(
            "skill_dagger_rounds {}: the skills' DAgger is for single-horizon skills; use 0 with multiple horizons",
            config.skill_dagger_rounds
        ));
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
        skill_success: BTreeMap::new(),
        segments: resolutions.iter().map(|v| v.segments).sum(),
        per_task: BTreeMap::new(),
    };
    let longest = *horizons.last().expect("at least two resolutions");
    let meta = SkillsMeta {
        validation,
        horizons: horizons.to_vec(),
        resolutions,
        ..skills_meta(demos, task_names, dataset, dataset_crc32, &PretrainConfig { horizon: longest, ..config.clone() })
    };
    let net = |e: NetError| e.to_string();
    let mut owned: Vec<(String, Vec<u8>)> = vec![(
        "encoder".into(),
        nets::to_bytes(&MultiSkillEncoder { encoder: vae.encoder.clone(), encoder_heads: vae.encoder_heads.clone() }).map_err(net)?,
    )];
    for (l, _) in horizons.iter().enumerate() {
        let (decoder, prior) = meta.sections_of(l);
        owned.push((decoder, nets::to_bytes(&vae.decoder(l)).map_err(net)?));
        owned.push((prior, nets::to_bytes(&vae.priors[l]).map_err(net)?));
    }
    owned.push(("obs_norm".into(), prepared.normaliser.to_bytes()));
    owned.extend(cloned.sections);
    let sections: Vec<(&str, &[u8])> = owned.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    let file = SkillsFile::encode(&meta, &sections);
    Ok(Pretrained { meta, file })
}

/// The encoder half of the VAE, as stored in the `encoder` section.
#[derive(Module, Debug)]
pub struct SkillEncoder {
    pub encoder: Lstm,
    pub encoder_head: Linear,
}

/// The networks of a skills file, loaded onto `device`: one decoder and one prior per
/// resolution ([`SkillsMeta::skill_horizons`] order; one for a one-resolution file).
pub struct LoadedSkills {
    pub meta: SkillsMeta,
    pub decoders: Vec<Mlp>,
    pub priors: Vec<GaussianPolicy>,
    pub normaliser: ObsNormaliser,
}

impl LoadedSkills {
    /// The decoder of a one-resolution file (the first resolution's otherwise).
    pub fn decoder(&self) -> &Mlp {
        &self.decoders[0]
    }

    /// The prior of a one-resolution file (the first resolution's otherwise).
    pub fn prior(&self) -> &GaussianPolicy {
        &self.priors[0]
    }
}

/// Loads the decoders, the priors and the dataset statistics of a skills file.
pub fn load(file: &SkillsFile, device: &Device) -> Result<LoadedSkills, String> {
    let m = &file.meta;
    let (mut decoders, mut priors) = (Vec::new(), Vec::new());
    for l in 0..m.skill_horizons().len() {
        let (decoder, prior) = m.sections_of(l);
        let blank = Mlp::new(m.obs_dim + m.latent_dim, m.hidden, m.act_dim, 1.0, device);
        decoders.push(nets::load_bytes(blank, file.section(&decoder)?).map_err(|e| format!("{decoder}: {e}"))?);
        let blank = GaussianPolicy::new(m.obs_dim, m.latent_dim, m.hidden, device);
        priors.push(nets::load_bytes(blank, file.section(&prior)?).map_err(|e| format!("{prior}: {e}"))?);
    }
    let normaliser = ObsNormaliser::from_bytes(file.section("obs_norm")?, m.obs_dim).map_err(|e| format!("obs_norm: {e}"))?;
    Ok(LoadedSkills { meta: m.clone(), decoders, priors, normaliser })
}

/// Loads the behaviour-cloned policy of `task` (for `ppo_bc`).
pub fn load_bc(file: &SkillsFile, task: praxis_proto::config::Task, device: &Device) -> Result<GaussianPolicy, String> {
    let m = &file.meta;
    nets::load_bytes(GaussianPolicy::new(m.obs_dim, m.act_dim, BC_HIDDEN, device), file.section(&format!("bc/{task}"))?)
        .map_err(|e| format!("bc/{task}: {e}"))
}

/// −log N(z; μ, σ) summed over dimensions (reference for the prior's NLL).
pub fn gaussian_nll(z: &[f32], mean: &[f32], log_std: &[f32]) -> f64 {
    z.iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&x, &m), &s)| 0.5 * ((f64::from(x) - f64::from(m)) / f64::from(s).exp()).powi(2) + f64::from(s) + HALF_LN_2PI)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two "skills" in a toy dataset: the action is +0.5 or −0.5 on every dimension for a
    /// whole episode, the observation does not tell which. Only z can.
    fn toy() -> (Vec<f32>, Vec<f32>, Vec<i64>, Vec<i32>) {
        let (mut obs, mut actions, mut ends, mut tasks) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut rng = Rng::new(9);
        for episode in 0..60 {
            let sign = if episode % 2 == 0 { 0.5 } else { -0.5 };
            for _ in 0..20 {
                obs.extend((0..3).map(|_| rng.normal() as f32));
                actions.extend((0..2).map(|_| sign + 0.05 * rng.normal() as f32));
            }
            ends.push(obs.len() as i64 / 3);
            tasks.push(0);
        }
        (obs, actions, ends, tasks)
    }

    #[test]
    fn the_decoder_reproduces_held_out_segments_better_than_the_mean_action() {
        let (obs, actions, ends, tasks) = toy();
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config =
            PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, horizon: 5, ..Default::default() };
        // The toy's one task is named reach (any task the BC policies are looked up by).
        let out = pretrain(&demos, &["reach".into()], "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
        let v = &out.meta.validation;
        // The mean action is ≈ 0, so its error is ≈ 0.25; the skills must do much better.
        assert!(v.mean_action_mse > 0.2, "{v:?}");
        assert!(v.reconstruction_mse < 0.25 * v.mean_action_mse, "{v:?}");
        let file = SkillsFile::parse(out.file).unwrap();
        let loaded = load(&file, &Device::flex()).unwrap();
        assert_eq!(loaded.meta.horizon, 5);
        load_bc(&file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
        assert!(load_bc(&file, praxis_proto::config::Task::SlipperyPush, &Device::flex()).unwrap_err().contains("bc/slippery_push"));
    }

    /// A toy expert for DAgger: every rollout visits one state the demonstrations never
    /// hold, (3, 3, 3), where it would act (0.9, 0.9); an episode succeeds when the
    /// policy's first action there is above 0.6. Row r is step r / episodes of episode
    /// r % episodes. It records what it was asked.
    #[derive(Default)]
    struct ToyExpert {
        asked: Vec<(usize, usize, f64, u64)>,
        rows: usize,
    }

    impl BcExpert for ToyExpert {
        fn rollouts(
            &mut self,
            task: usize,
            episodes: usize,
            beta: f64,
            seed: u64,
            policy: &mut RolloutPolicy<'_>,
        ) -> Result<ExpertRollouts, String> {
            self.asked.push((task, episodes, beta, seed));
            let obs = vec![3.0; self.rows * 3];
            let rows: Vec<RowOf> = (0..self.rows).map(|r| RowOf { episode: r % episodes, step: r / episodes }).collect();
            let actions = policy(&obs, &rows);
            let successes = actions.chunks(2).take(episodes).filter(|a| a[0] > 0.6).count();
            let episode_of_row = rows.iter().map(|r| r.episode as u32).collect();
            Ok(ExpertRollouts { obs, labels: vec![0.9; self.rows * 2], episode_of_row, episodes, successes })
        }
    }

    #[test]
    fn dagger_adds_the_experts_labels_of_the_visited_states_and_measures_the_clone() {
        let (obs, actions, ends, tasks) = toy();
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config = PretrainConfig {
            steps: 5,
            bc_steps: 100,
            dagger_steps: 150,
            dagger_episodes: 10,
            bc_eval_episodes: 10,
            hidden: 16,
            encoder_hidden: 16,
            batch: 16,
            horizon: 5,
            skill_dagger_rounds: 0,
            ..Default::default()
        };
        let names = ["reach".to_string()];
        // Cloning the demonstrations alone: the state was never shown, the clone acts ≈ 0 there.
        let mut expert = ToyExpert { rows: 200, ..Default::default() };
        let cloned = pretrain(
            &demos,
            &names,
            "toy",
            0,
            &PretrainConfig { dagger_rounds: 0, ..config.clone() },
            Some(&mut expert),
            &mut |_, _, _, _| {},
        )
        .unwrap();
        assert_eq!(cloned.meta.validation.bc_success["reach"], 0.0);
        assert_eq!(expert.asked.len(), 2, "only the skills' and the clone's evaluations: {:?}", expert.asked);
        // Four rounds: β halves each round, each round has its own seed, then the evaluation
        // at β = 0 (after the skills' evaluation, the first question).
        let mut expert = ToyExpert { rows: 200, ..Default::default() };
        let out = pretrain(&demos, &names, "toy", 0, &config, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
        assert_eq!(expert.asked[0].2, 0.0);
        expert.asked.remove(0);
        let betas: Vec<f64> = expert.asked.iter().map(|a| a.2).collect();
        assert_eq!(betas, [0.5, 0.25, 0.125, 0.0625, 0.0]);
        let mut seeds: Vec<u64> = expert.asked.iter().map(|a| a.3).collect();
        seeds.dedup();
        assert_eq!(seeds.len(), 5, "{:?}", expert.asked);
        assert!(expert.asked.iter().all(|a| a.0 == 0 && a.1 == 10));
        assert_eq!(out.meta.validation.bc_success["reach"], 1.0, "the clone acts as the expert there now");
        let again = SkillsFile::parse(out.file).unwrap();
        assert_eq!(again.meta.validation.bc_success, out.meta.validation.bc_success, "the skills file keeps it");
        // Without an expert nothing is measured, and nothing is recorded.
        let plain = pretrain(&demos, &names, "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
        assert!(plain.meta.validation.bc_success.is_empty());
        // An expert whose rows do not fit is refused, naming the round.
        struct Torn;
        impl BcExpert for Torn {
            fn rollouts(&mut self, _: usize, episodes: usize, _: f64, _: u64, _: &mut RolloutPolicy<'_>) -> Result<ExpertRollouts, String> {
                Ok(ExpertRollouts { obs: vec![0.0; 6], labels: vec![0.0; 3], episode_of_row: vec![0; 2], episodes, successes: 0 })
            }
        }
        let no_eval = PretrainConfig { bc_eval_episodes: 0, ..config.clone() };
        let err = pretrain(&demos, &names, "toy", 0, &no_eval, Some(&mut Torn), &mut |_, _, _, _| {}).err().unwrap();
        assert!(err.contains("bc reach, DAgger round 1") && err.contains("6 observation and 3 label values"), "{err}");
        let skill_rounds = PretrainConfig { skill_dagger_rounds: 1, ..config.clone() };
        let err = pretrain(&demos, &names, "toy", 0, &skill_rounds, Some(&mut Torn), &mut |_, _, _, _| {}).err().unwrap();
        assert!(err.contains("skills reach, DAgger round 1") && err.contains("6 observation and 3 label values"), "{err}");
    }

    /// The skills' DAgger: the skills drive (z from the prior every H steps), the expert's
    /// labels of the states they visit join the windows, and the decoder then acts as the
    /// expert there; the skills' success is measured before and after, and only the skills
    /// change (the BC policies train on their own stream).
    #[test]
    fn skill_dagger_trains_the_skills_on_the_states_they_visit_with_the_experts_labels() {
        let (obs, actions, ends, tasks) = toy();
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config = PretrainConfig {
            steps: 200,
            bc_steps: 20,
            dagger_rounds: 0,
            skill_dagger_rounds: 0,
            skill_dagger_episodes: 10,
            skill_dagger_steps: 200,
            bc_eval_episodes: 10,
            hidden: 32,
            encoder_hidden: 32,
            batch: 32,
            horizon: 5,
            ..Default::default()
        };
        let names = ["reach".to_string()];
        let mut expert = ToyExpert { rows: 200, ..Default::default() };
        let before = pretrain(&demos, &names, "toy", 0, &config, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
        let mut expert = ToyExpert { rows: 200, ..Default::default() };
        let rounds = PretrainConfig { skill_dagger_rounds: 2, ..config.clone() };
        let after = pretrain(&demos, &names, "toy", 0, &rounds, Some(&mut expert), &mut |_, _, _, _| {}).unwrap();
        // Two rounds (β 0.5, 0.25), the skills' evaluation, the clone's evaluation.
        let betas: Vec<f64> = expert.asked.iter().map(|a| a.2).collect();
        assert_eq!(betas, [0.5, 0.25, 0.0, 0.0]);
        assert!(expert.asked.iter().all(|a| a.1 == 10));
        let (b, a) = (&before.meta.validation, &after.meta.validation);
        println!("skills' success before {:?}, after {:?}", b.skill_success, a.skill_success);
        assert!(a.skill_success["reach"] >= 0.8, "the decoder acts as the expert at (3, 3, 3) now: {a:?}");
        assert!(b.skill_success["reach"] <= 0.5, "{b:?}");
        // The decoder's own action there, for z from the prior.
        let loaded = load(&SkillsFile::parse(after.file.clone()).unwrap(), &Device::flex()).unwrap();
        let normaliser = ObsNormaliser::from_bytes(SkillsFile::parse(after.file.clone()).unwrap().section("obs_norm").unwrap(), 3).unwrap();
        let mut state = vec![3.0f32; 3];
        normaliser.apply(&mut state);
        let z = to_vec(loaded.prior().mean.forward(tensor2(state.clone(), 1, 3, &Device::flex())));
        let action = to_vec(decode(loaded.decoder(), tensor2([state, z].concat(), 1, 7, &Device::flex())));
        assert!(action.iter().all(|v| (v - 0.9).abs() < 0.1), "{action:?}");
        // The demonstrations' segments are still reproduced.
        assert!(a.reconstruction_mse < 0.25 * a.mean_action_mse, "{a:?}");
        // The same seed gives the same skills.
        let again =
            pretrain(&demos, &names, "toy", 0, &rounds, Some(&mut ToyExpert { rows: 200, ..Default::default() }), &mut |_, _, _, _| {})
                .unwrap();
        let decoded = |file: Vec<u8>| {
            let loaded = load(&SkillsFile::parse(file).unwrap(), &Device::flex()).unwrap();
            let obs_z: Vec<f32> = obs[..300].chunks(3).flat_map(|o| o.iter().copied().chain([0.3, -0.2, 0.1, 0.0])).collect();
            to_vec(decode(loaded.decoder(), tensor2(obs_z, 100, 7, &Device::flex())))
        };
        assert_eq!(decoded(after.file.clone()), decoded(again.file));
        assert_eq!(again.meta.validation, after.meta.validation);
        // The BC policies are the same numbers.
        let (fb, fa) = (SkillsFile::parse(before.file).unwrap(), SkillsFile::parse(after.file).unwrap());
        let bc_actions = |file: &SkillsFile| {
            let policy = load_bc(file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
            to_vec(policy.mean.forward(tensor2(obs[..300].to_vec(), 100, 3, &Device::flex())))
        };
        assert_eq!(bc_actions(&fb), bc_actions(&fa));
    }

    /// Per-task validation: a dataset of a learnable task and one whose actions are noise
    /// reports each task's own error, and the tasks' segments add up to all of them.
    #[test]
    fn validation_reports_each_tasks_own_reconstruction() {
        let (obs, mut actions, ends, mut tasks) = toy();
        let mut rng = Rng::new(4);
        for episode in 0..ends.len() {
            if episode % 4 >= 2 {
                tasks[episode] = 1;
                let start = if episode == 0 { 0 } else { ends[episode - 1] as usize };
                for a in &mut actions[start * 2..ends[episode] as usize * 2] {
                    *a = 0.5 * rng.normal() as f32;
                }
            }
        }
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config =
            PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, horizon: 5, ..Default::default() };
        let names = ["reach".to_string(), "slippery_push".to_string()];
        let out = pretrain(&demos, &names, "toy", 0, &config, None, &mut |_, _, _, _| {}).unwrap();
        let v = &out.meta.validation;
        let (learnable, noise) = (&v.per_task["reach"], &v.per_task["slippery_push"]);
        assert_eq!(learnable.segments + noise.segments, v.segments);
        assert!(learnable.reconstruction_mse < 0.25 * learnable.mean_action_mse, "{learnable:?}");
        assert!(noise.reconstruction_mse > 3.0 * learnable.reconstruction_mse, "{noise:?} vs {learnable:?}");
        let weighted = (learnable.reconstruction_mse * learnable.segments as f64 + noise.reconstruction_mse * noise.segments as f64)
            / v.segments as f64;
        assert!((weighted - v.reconstruction_mse).abs() < 1e-4 * v.reconstruction_mse.max(1e-6), "{weighted} vs {v:?}");
        let again = SkillsFile::parse(out.file).unwrap();
        assert_eq!(again.meta.validation.per_task, v.per_task, "the skills file keeps them");
    }

    #[test]
    fn malformed_demonstrations_are_refused_with_the_array_named() {
        let (obs, actions, ends, tasks) = toy();
        let base = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let names = ["toy".to_string()];
        let bad_ends = vec![5i64, 3];
        let bad_tasks = vec![0, 1];
        for (demos, needle) in [
            (Demos { actions: &actions[1..], ..base }, "actions"),
            (Demos { episode_ends: &bad_ends, task_id: &bad_tasks[..2], ..base }, "episode_ends[1]"),
            (Demos { task_id: &bad_tasks, episode_ends: &ends[..2], ..base }, "task_id[1]"),
        ] {
            let err = pretrain(&demos, &names, "toy", 0, &PretrainConfig { steps: 1, ..Default::default() }, None, &mut |_, _, _, _| {})
                .err()
                .unwrap();
            assert!(err.contains(needle), "{needle}: {err}");
        }
    }

    #[test]
    fn the_multi_resolution_vae_shares_its_trunks_and_sums_the_elbos() {
        let (obs, actions, ends, tasks) = toy();
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config = PretrainConfig { hidden: 8, encoder_hidden: 8, latent_dim: 2, batch: 4, ..Default::default() };
        let device = Device::flex();
        let _seeded = praxis_policy::nets::seed(&device, 5);
        let vae = MultiSkillVae::new(3, 2, 2, &config, &device);
        // Shapes: per resolution a last encoder layer and a first decoder layer; the rest once.
        assert_eq!((vae.encoder_heads.len(), vae.decoder_firsts.len(), vae.priors.len()), (2, 2, 2));
        assert_eq!(vae.decoder_firsts[1].weight.dims(), [3 + 2, 8]);
        assert_eq!((vae.decoder_mid.weight.dims(), vae.decoder_out.weight.dims()), ([8, 8], [8, 2]));
        assert_ne!(to_vec(vae.decoder_firsts[0].weight.val()), to_vec(vae.decoder_firsts[1].weight.val()));
        assert_eq!(
            to_vec(vae.decoder(0).l2.weight.val()),
            to_vec(vae.decoder(1).l2.weight.val()),
            "the decoders share their deeper layers"
        );
        // Reference: resolution l's VAE assembled as a one-resolution VAE from its parts; the
        // multi-resolution loss of each resolution is that VAE's, and the total their sum.
        let prepared = Prepared::new(&demos, &["reach".into()], &config, &[2, 4]).unwrap();
        let mut total = 0.0f64;
        let mut reference_total = 0.0f64;
        for (l, h) in [2usize, 4].into_iter().enumerate() {
            let (train, _) = prepared.windows(&demos, h).unwrap();
            let batch = window_batch(Rows::of_demos(&prepared, &demos), &train[..4], h, &device);
            let (mean, log_std) = posterior(&vae.encoder, &vae.encoder_heads[l], batch.segments.clone());
            assert_eq!((mean.dims(), log_std.dims()), ([4, 2], [4, 2]));
            let (mse, kl, nll, decoded) = losses(&vae.view(l), &batch, h, None);
            assert_eq!(decoded.dims(), [4 * h, 2]);
            let one = SkillVae {
                encoder: vae.encoder.clone(),
                encoder_head: vae.encoder_heads[l].clone(),
                decoder: vae.decoder(l),
                prior: vae.priors[l].clone(),
            };
            let (r_mse, r_kl, r_nll, _) = losses(&one.view(), &batch, h, None);
            let elbo = |m: Tensor<1>, k: Tensor<1>, n: Tensor<1>| f64::from((m + k * config.beta + n).into_scalar::<f32>());
            total += elbo(mse, kl, nll);
            reference_total += elbo(r_mse, r_kl, r_nll);
        }
        assert!((total - reference_total).abs() < 1e-5, "{total} vs {reference_total}");
    }

    #[test]
    fn multi_resolution_pretraining_reports_each_horizon_and_loads_every_decoder() {
        let (obs, actions, ends, tasks) = toy();
        let demos = Demos { obs: &obs, actions: &actions, episode_ends: &ends, task_id: &tasks, obs_dim: 3, act_dim: 2 };
        let config = PretrainConfig { steps: 300, bc_steps: 20, hidden: 32, encoder_hidden: 32, batch: 32, ..Default::default() };
        let out = pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[3, 6], None, &mut |_, _, _, _| {}).unwrap();
        let m = &out.meta;
        assert_eq!((m.horizon, m.horizons.clone(), m.resolutions.len()), (6, vec![3, 6], 2));
        for (h, v) in m.horizons.iter().zip(&m.resolutions) {
            assert!(v.reconstruction_mse < 0.25 * v.mean_action_mse, "H = {h}: {v:?}");
        }
        let file = SkillsFile::parse(out.file).unwrap();
        let loaded = load(&file, &Device::flex()).unwrap();
        assert_eq!((loaded.decoders.len(), loaded.priors.len()), (2, 2));
        load_bc(&file, praxis_proto::config::Task::Reach, &Device::flex()).unwrap();
        let err = pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[6, 3], None, &mut |_, _, _, _| {}).err().unwrap();
        assert!(err.contains("ascending"), "{err}");
        let err = pretrain_multires(&demos, &["reach".into()], "toy", 0, &config, &[3, 40], None, &mut |_, _, _, _| {}).err().unwrap();
        assert!(err.contains("40-step windows"), "{err}");
        let dagger = PretrainConfig { skill_dagger_rounds: 2, ..config };
        let err = pretrain_multires(&demos, &["reach".into()], "toy", 0, &dagger, &[3, 6], None, &mut |_, _, _, _| {}).err().unwrap();
        assert!(err.contains("skill_dagger_rounds 2"), "{err}");
    }

    #[test]
    fn gaussian_nll_by_hand() {
        assert!((gaussian_nll(&[0.0], &[0.0], &[0.0]) - HALF_LN_2PI).abs() < 1e-12);
        assert!((gaussian_nll(&[1.0], &[0.0], &[0.0]) - (0.5 + HALF_LN_2PI)).abs() < 1e-12);
    }
}
