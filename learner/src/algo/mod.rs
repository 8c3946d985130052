//! The algorithm seam: the epoch loop (`run.rs`: publish → collect → update → metrics →
//! checkpoint) knows no algorithm by name. Each algorithm is one module of this folder
//! implementing [`Algorithm`] — its segment layout, its update, the weight sections its
//! actors run, its checkpoint records and their restore — reading its own config section.
//! A module says which [`Algo`]s it serves (`pub const ALGOS`) and how it is built
//! (`pub fn build`); [`MODULES`] lists every module, and [`build`] picks the one serving a
//! run's algo.

use std::collections::BTreeMap;
use std::path::Path;

use burn::tensor::Device;
use praxis_proto::config::{Algo, RunConfig};
use praxis_proto::frame::Segment;

use crate::error::AlgoError;
use crate::nets::NetError;
use crate::rng::Rng;
use crate::trajectory::{EpisodeStats, EpisodeTracker};

pub mod dapg;
pub mod flat;
pub mod hippo;
pub mod sac;
pub mod skill;
pub mod skill_critic;
pub mod spirl_sac;

/// Every algorithm module: its name, the algos it serves and its constructor. Declared
/// here, not found by a build script: a new algorithm's learner is its file and a row.
pub const MODULES: &[Module] = &[
    Module { name: "flat", algos: flat::ALGOS, build: flat::build },
    Module { name: "dapg", algos: dapg::ALGOS, build: dapg::build },
    Module { name: "skill", algos: skill::ALGOS, build: skill::build },
    Module { name: "hippo", algos: hippo::ALGOS, build: hippo::build },
    Module { name: "sac", algos: sac::ALGOS, build: sac::build },
    Module { name: "spirl_sac", algos: spirl_sac::ALGOS, build: spirl_sac::build },
    Module { name: "skill_critic", algos: skill_critic::ALGOS, build: skill_critic::build },
];

/// An algorithm module's constructor.
pub type Builder = fn(&RunConfig, &Device) -> Result<Box<dyn Algorithm>, AlgoError>;

/// One algorithm module: the algos it serves and its constructor.
pub struct Module {
    pub name: &'static str,
    pub algos: &'static [Algo],
    pub build: Builder,
}

/// A named file of a checkpoint folder (`model.bpk`, `skill.json`, …).
pub type Record = (String, Vec<u8>);

/// What one epoch's update reports.
pub struct EpochUpdate {
    /// Scalars for metrics.csv and TensorBoard (`high/policy_loss`, `time/build_s`, …).
    pub scalars: BTreeMap<String, f64>,
    /// The episodes that ended in the epoch.
    pub episodes: EpisodeStats,
    /// Per-sample values for TensorBoard histograms (`alpha`, `rnd/error`, …).
    pub histograms: BTreeMap<String, Vec<f64>>,
}

/// One learning algorithm on the runtime.
pub trait Algorithm {
    /// Auxiliary floats per step its actors record (the segment layout's `aux_dim`).
    fn aux_dim(&self) -> usize;

    /// The sections of the weight blob its actors run next, `obs_norm` included, for the
    /// version published after `total_env_steps` env steps.
    fn sections(&self, total_env_steps: u64) -> Result<Vec<(String, Vec<u8>)>, NetError>;

    /// Updates on one epoch's accepted segments (every one of the epoch's policy
    /// version); `tracker` follows episodes across epochs, `rng` is the learner's
    /// minibatch stream.
    fn update(&mut self, segments: Vec<Segment>, tracker: &mut EpisodeTracker, rng: &mut Rng) -> EpochUpdate;

    /// The files of a checkpoint: networks, optimizers and the algorithm's own state.
    fn records(&self) -> Result<Vec<Record>, NetError>;

    /// Checkpoint files that do not change once written (a replay buffer's blocks), which
    /// consecutive checkpoints share on disk; restored by [`Algorithm::restore`] with the rest.
    fn shared_records(&self) -> Vec<crate::checkpoint::SharedFile> {
        Vec::new()
    }

    /// Restores what [`Algorithm::records`] wrote to `dir`; errors name the file.
    fn restore(&mut self, dir: &Path) -> Result<(), AlgoError>;
}

/// The algorithm of `config.algo`, built by the module that serves it, its networks
/// initialised from `device`'s seeded stream.
pub fn build(config: &RunConfig, device: &Device) -> Result<Box<dyn Algorithm>, AlgoError> {
    let module = MODULES
        .iter()
        .find(|m| m.algos.contains(&config.algo))
        .ok_or_else(|| AlgoError::Config(format!("algo = {:?}: no learner module serves it", config.algo.name())))?;
    (module.build)(config, device)
}

/// A running observation normaliser as an algorithm's JSON record holds it (`flat.json`,
/// and flattened into `hippo.json`): the fields `obs_norm_mean`, `obs_norm_var`,
/// `obs_norm_count`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct NormaliserRecord {
    obs_norm_mean: Vec<f64>,
    obs_norm_var: Vec<f64>,
    obs_norm_count: f64,
}

impl NormaliserRecord {
    pub(crate) fn of(normaliser: &crate::norm::ObsNormaliser) -> Self {
        Self { obs_norm_mean: normaliser.mean.clone(), obs_norm_var: normaliser.var.clone(), obs_norm_count: normaliser.count }
    }

    /// The normaliser, if it has the task's `obs_dim` values; the error names `file` of `dir`.
    pub(crate) fn restore(self, dir: &Path, file: &str, obs_dim: usize) -> Result<crate::norm::ObsNormaliser, AlgoError> {
        if self.obs_norm_mean.len() != obs_dim || self.obs_norm_var.len() != obs_dim {
            let reason = format!("{} normaliser values, the task has {obs_dim}", self.obs_norm_mean.len());
            return Err(AlgoError::checkpoint(dir.join(file), reason));
        }
        Ok(crate::norm::ObsNormaliser { mean: self.obs_norm_mean, var: self.obs_norm_var, count: self.obs_norm_count })
    }
}

/// An optimizer's state as bytes, for a record.
pub(crate) fn optimizer_bytes(optimizer: &burn::optim::ModuleOptimizer) -> Result<Vec<u8>, NetError> {
    optimizer.into_bytes().map(|b| b.to_vec()).map_err(|e| NetError::Record(format!("{e:?}")))
}

/// Reads the JSON record `name` of a checkpoint folder.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(dir: &Path, name: &str) -> Result<T, AlgoError> {
    let path = dir.join(name);
    let bytes = std::fs::read(&path).map_err(|e| AlgoError::checkpoint(&path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| AlgoError::checkpoint(&path, e))
}

/// Reads the burnpack record `name` (`<name>.bpk`) of a checkpoint folder.
pub(crate) fn read_record(dir: &Path, name: &str) -> Result<Vec<u8>, AlgoError> {
    let path = dir.join(format!("{name}.bpk"));
    std::fs::read(&path).map_err(|e| AlgoError::checkpoint(&path, e))
}

/// Loads the record `name` of `dir` into `module`; a record that does not fit names its file.
pub(crate) fn load_record<M: burn::module::Module>(module: M, dir: &Path, name: &str) -> Result<M, AlgoError> {
    let bytes = read_record(dir, name)?;
    crate::nets::load_bytes(module, &bytes).map_err(|e| AlgoError::checkpoint(dir.join(format!("{name}.bpk")), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_algo_is_served_by_exactly_one_module() {
        for &algo in Algo::ALL {
            let serving: Vec<&str> = MODULES.iter().filter(|m| m.algos.contains(&algo)).map(|m| m.name).collect();
            assert_eq!(serving.len(), 1, "{algo}: served by {serving:?}");
        }
        assert!(MODULES.iter().all(|m| !m.algos.is_empty()), "a module serves some algo");
    }
}
