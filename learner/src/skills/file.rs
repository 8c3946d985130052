//! Loading what a skills file holds: the skills for a skill-based run, the BC policy of a
//! task.

use super::*;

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

/// Loads the policy of `task` cloned from the demonstrations alone (for `ppo_bc`).
pub fn load_bc(file: &SkillsFile, task: praxis_proto::config::Task, device: &Device) -> Result<GaussianPolicy, String> {
    load_bc_section(file, &format!("bc/{task}"), device)
}

/// Loads the DAgger clone of `task` (for `ppo_bc_dagger`); a file made without DAgger
/// rounds has none, which the error says.
pub fn load_bc_dagger(file: &SkillsFile, task: praxis_proto::config::Task, device: &Device) -> Result<GaussianPolicy, String> {
    load_bc_section(file, &format!("bc_dagger/{task}"), device)
        .map_err(|e| format!("{e} (the skills file was made without DAgger rounds: `praxis pretrain --dagger-rounds 4`)"))
}

fn load_bc_section(file: &SkillsFile, section: &str, device: &Device) -> Result<GaussianPolicy, String> {
    let m = &file.meta;
    nets::load_bytes(GaussianPolicy::new(m.obs_dim, m.act_dim, BC_HIDDEN, device), file.section(section)?)
        .map_err(|e| format!("{section}: {e}"))
}

/// The demonstrations of `task` its BC policy was cloned on: raw observations `[n, obs]`
/// and actions `[n, act]`.
pub fn load_demos(file: &SkillsFile, task: praxis_proto::config::Task) -> Result<(Vec<f32>, Vec<f32>), String> {
    let m = &file.meta;
    let read = |what: &str| -> Result<Vec<f32>, String> {
        let name = format!("demos/{task}/{what}");
        praxis_proto::weights::f32s_from_bytes(file.section(&name)?).map_err(|e| format!("{name}: {e}"))
    };
    let (obs, actions) = (read("obs")?, read("actions")?);
    let n = obs.len() / m.obs_dim.max(1);
    if n == 0 || obs.len() != n * m.obs_dim || actions.len() != n * m.act_dim {
        return Err(format!("demos/{task}: {} observation and {} action values do not make whole steps", obs.len(), actions.len()));
    }
    Ok((obs, actions))
}

/// −log N(z; μ, σ) summed over dimensions (reference for the prior's NLL).
pub fn gaussian_nll(z: &[f32], mean: &[f32], log_std: &[f32]) -> f64 {
    z.iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&x, &m), &s)| 0.5 * ((f64::from(x) - f64::from(m)) / f64::from(s).exp()).powi(2) + f64::from(s) + HALF_LN_2PI)
        .sum()
}
