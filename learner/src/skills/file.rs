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

/// A section of `file` loaded by `load`; a missing or ill-fitting one is named.
fn section<T, E: std::fmt::Display>(file: &SkillsFile, name: &str, load: impl FnOnce(&[u8]) -> Result<T, E>) -> Result<T, SkillsError> {
    let fail = |reason: String| SkillsError::Section { section: name.to_string(), reason };
    load(file.section(name).map_err(fail)?).map_err(|e| fail(e.to_string()))
}

/// Loads the decoders, the priors and the dataset statistics of a skills file.
pub fn load(file: &SkillsFile, device: &Device) -> Result<LoadedSkills, SkillsError> {
    let m = &file.meta;
    let (mut decoders, mut priors) = (Vec::new(), Vec::new());
    for l in 0..m.skill_horizons().len() {
        let (decoder, prior) = m.sections_of(l);
        let blank = Mlp::new(m.obs_dim + m.latent_dim, m.hidden, m.act_dim, 1.0, device);
        decoders.push(section(file, &decoder, |bytes| nets::load_bytes(blank, bytes))?);
        let blank = GaussianPolicy::new(m.obs_dim, m.latent_dim, m.hidden, device);
        priors.push(section(file, &prior, |bytes| nets::load_bytes(blank, bytes))?);
    }
    let normaliser = section(file, "obs_norm", |bytes| ObsNormaliser::from_bytes(bytes, m.obs_dim))?;
    Ok(LoadedSkills { meta: m.clone(), decoders, priors, normaliser })
}

/// Loads the policy of `task` cloned from the demonstrations alone (for `ppo_bc`).
pub fn load_bc(file: &SkillsFile, task: praxis_proto::config::Task, device: &Device) -> Result<GaussianPolicy, SkillsError> {
    load_bc_section(file, &format!("bc/{task}"), device)
}

/// Loads the DAgger clone of `task` (for `ppo_bc_dagger`); a file made without DAgger
/// rounds has none, which the error says.
pub fn load_bc_dagger(file: &SkillsFile, task: praxis_proto::config::Task, device: &Device) -> Result<GaussianPolicy, SkillsError> {
    load_bc_section(file, &format!("bc_dagger/{task}"), device).map_err(|e| match e {
        SkillsError::Section { section, reason } => SkillsError::Section {
            section,
            reason: format!("{reason} (the skills file was made without DAgger rounds: `praxis pretrain --dagger-rounds 4`)"),
        },
        other => other,
    })
}

fn load_bc_section(file: &SkillsFile, name: &str, device: &Device) -> Result<GaussianPolicy, SkillsError> {
    let m = &file.meta;
    section(file, name, |bytes| nets::load_bytes(GaussianPolicy::new(m.obs_dim, m.act_dim, BC_HIDDEN, device), bytes))
}

/// The demonstrations of `task` its BC policy was cloned on: raw observations `[n, obs]`
/// and actions `[n, act]`.
pub fn load_demos(file: &SkillsFile, task: praxis_proto::config::Task) -> Result<(Vec<f32>, Vec<f32>), SkillsError> {
    let m = &file.meta;
    let read = |what: &str| section(file, &format!("demos/{task}/{what}"), praxis_proto::weights::f32s_from_bytes);
    let (obs, actions) = (read("obs")?, read("actions")?);
    let n = obs.len() / m.obs_dim.max(1);
    if n == 0 || obs.len() != n * m.obs_dim || actions.len() != n * m.act_dim {
        let reason = format!("{} observation and {} action values do not make whole steps", obs.len(), actions.len());
        return Err(SkillsError::Section { section: format!("demos/{task}"), reason });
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
