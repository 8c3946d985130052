//! The skill VAE's networks (one resolution, and several from one shared trunk), the
//! demonstration windows they train on and their losses.

use super::*;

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

    pub(super) fn view(&self) -> VaeView<'_> {
        VaeView { encoder: &self.encoder, head: &self.encoder_head, decoder: Decoder::Whole(&self.decoder), prior: &self.prior }
    }
}

/// The posterior of an LSTM encoder and its last layer (see [`SkillVae::posterior`]).
pub(super) fn posterior(encoder: &Lstm, head: &Linear, segments: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
    let (_, state) = encoder.forward(segments, None);
    let out = head.forward(state.hidden);
    let latent = out.dims()[1] / 2;
    let mean = out.clone().narrow(1, 0, latent);
    let log_std = out.narrow(1, latent, latent).clamp(-10.0, 2.0);
    (mean, log_std)
}

/// L skill VAEs, one per horizon, trained in one pass (docs/algorithms.md, multi-resolution skills; the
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

    pub(super) fn view(&self, l: usize) -> VaeView<'_> {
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
pub(super) enum Decoder<'a> {
    Whole(&'a Mlp),
    Shared { first: &'a Linear, mid: &'a Linear, out: &'a Linear },
}

impl Decoder<'_> {
    /// a = tanh(decoder(s, z)), as [`decode`].
    pub(super) fn decode(&self, obs_z: Tensor<2>) -> Tensor<2> {
        match self {
            Decoder::Whole(mlp) => decode(mlp, obs_z),
            Decoder::Shared { first, mid, out } => nets::tanh(out.forward(nets::tanh(mid.forward(nets::tanh(first.forward(obs_z)))))),
        }
    }
}

/// One resolution's VAE: what [`losses`] needs.
pub(super) struct VaeView<'a> {
    pub(super) encoder: &'a Lstm,
    pub(super) head: &'a Linear,
    pub(super) decoder: Decoder<'a>,
    pub(super) prior: &'a GaussianPolicy,
}

pub use praxis_policy::hier::decode;

/// H-step windows of the demonstrations: (first step, episode index) of every window that
/// fits inside its episode.
pub(super) fn windows(demos: &Demos<'_>, horizon: usize, episodes: &[usize]) -> Vec<(usize, usize)> {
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
pub(super) fn check(demos: &Demos<'_>, task_names: &[String]) -> Result<usize, PretrainError> {
    check_demos(demos, task_names).map_err(PretrainError::Demos)
}

/// [`check`]'s tests, each failure a sentence naming the value.
fn check_demos(demos: &Demos<'_>, task_names: &[String]) -> Result<usize, String> {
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
pub(super) struct WindowBatch {
    pub(super) segments: Tensor<3>,
    pub(super) obs: Tensor<2>,
    pub(super) actions: Tensor<2>,
    pub(super) first_obs: Tensor<2>,
    pub(super) rows: usize,
}

/// Step rows windows are cut from: normalised observations `[steps, od]` and actions
/// `[steps, ad]` (the demonstrations', and the skills' DAgger data after them).
#[derive(Debug, Clone, Copy)]
pub(super) struct Rows<'a> {
    pub(super) obs: &'a [f32],
    pub(super) actions: &'a [f32],
    pub(super) od: usize,
    pub(super) ad: usize,
}

impl<'a> Rows<'a> {
    pub(super) fn of_demos(prepared: &'a Prepared, demos: &Demos<'a>) -> Self {
        Self { obs: &prepared.norm_obs, actions: demos.actions, od: demos.obs_dim, ad: demos.act_dim }
    }
}

pub(super) fn window_batch(rows: Rows<'_>, picks: &[(usize, usize)], horizon: usize, device: &Device) -> WindowBatch {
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
pub(super) fn repeat_rows(z: Tensor<2>, horizon: usize) -> Tensor<2> {
    let [b, n] = z.dims();
    z.unsqueeze_dim::<3>(1).expand([b, horizon, n]).reshape([b * horizon, n])
}

/// The per-batch losses: (reconstruction MSE, KL per segment, prior NLL per segment), and
/// the decoded actions.
pub(super) fn losses(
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
