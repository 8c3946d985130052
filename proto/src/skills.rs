//! The skills file written by `praxis pretrain` and read by the coordinator (to validate
//! a run), the learner and the actors.
//!
//! Layout: a little-endian CRC32 of the rest, then a blob of named sections
//! ([`crate::weights::encode_blob`]):
//!
//! | section | contents |
//! |---|---|
//! | `meta` | [`SkillsMeta`] as JSON |
//! | `encoder` | burnpack of the LSTM posterior q(z \| s, a) |
//! | `decoder` | burnpack of the closed-loop decoder π_off(a \| s, z) |
//! | `prior` | burnpack of the skill prior p(z \| s_0) (a Gaussian policy over z) |
//! | `obs_norm` | the dataset's observation statistics (mean, var, count) |
//! | `bc/<task>` | burnpack of a flat Gaussian policy per task cloned from the demonstrations alone (for `ppo_bc`) |
//! | `bc_dagger/<task>` | the same after DAgger rounds with the scripted controller as the expert (for `ppo_bc_dagger`), where they ran |
//! | `demos/<task>/obs`, `demos/<task>/actions` | the raw demonstration steps it was cloned on (f32, `[n, obs]` and `[n, act]`) |
//!
//! A multi-resolution file (`praxis pretrain --horizons 5,10,20`, docs/algorithms.md, multi-resolution skills) lists
//! its horizons in `meta.horizons` and holds, instead of `decoder` and `prior`, one
//! `decoder/h<H>` and one `prior/h<H>` per horizon. Its VAEs were trained with shared
//! trunks (the LSTM encoder and the decoder's deeper layers); each `decoder/h<H>` is a
//! complete decoder of the one-resolution shape, so the shared layers appear in each.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::weights::{Blob, encode_blob};

/// Bumped whenever the networks or the training change what a skills file holds.
pub const SKILLS_FORMAT: &str = "praxis-skills-3";

/// What `praxis pretrain` measured on the held-out episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SkillsValidation {
    /// Mean squared error of the decoder's actions given the posterior mean z.
    pub reconstruction_mse: f64,
    /// The same error of always predicting the training set's mean action.
    pub mean_action_mse: f64,
    /// KL(q(z | segment) ‖ N(0, I)), per segment.
    pub kl: f64,
    /// −log p(z | s_0) of the posterior mean, per segment.
    pub prior_nll: f64,
    /// Held-out action MSE per task of the clone of the demonstrations (`bc/<task>`).
    pub bc_mse: BTreeMap<String, f64>,
    /// Success rate of each task's behaviour-cloned policy (its mean action) on fresh
    /// source episodes, where an expert could run them (`praxis pretrain`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bc_success: BTreeMap<String, f64>,
    /// The same of the DAgger clone (`bc_dagger/<task>`, `ppo_bc_dagger`'s start), where
    /// DAgger ran.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bc_dagger_mse: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bc_dagger_success: BTreeMap<String, f64>,
    /// Success rate of the skills as a policy (z drawn from the prior every H steps, the
    /// decoder's action), where a skill-based run starts, on fresh source episodes of each
    /// task, where an expert could run them (`praxis pretrain`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub skill_success: BTreeMap<String, f64>,
    pub segments: u64,
    /// The same measures on each task's held-out segments (a dataset mixes tasks; one task's
    /// skills can be far worse than the mean says).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub per_task: BTreeMap<String, TaskValidation>,
}

/// Held-out measures of the skills on one task's segments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TaskValidation {
    pub reconstruction_mse: f64,
    pub mean_action_mse: f64,
    pub prior_nll: f64,
    pub segments: u64,
}

/// The `meta` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillsMeta {
    pub format: String,
    /// Dataset kind (`block` or `hook`) and the CRC32 of the dataset file it came from.
    pub dataset: String,
    pub dataset_crc32: u32,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Skill horizon H: the segment length of every skill-based run on these skills.
    pub horizon: usize,
    pub latent_dim: usize,
    /// Width of the decoder's and the prior's hidden layers.
    pub hidden: usize,
    pub encoder_hidden: usize,
    /// Tasks of the dataset: the tasks the skills serve, with a `bc/<task>` section each.
    pub tasks: Vec<String>,
    pub train_steps: u64,
    pub beta: f64,
    pub validation: SkillsValidation,
    /// A multi-resolution file's horizons, ascending (`horizon` is the longest); empty for
    /// a one-resolution file.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub horizons: Vec<usize>,
    /// A multi-resolution file's held-out validation per horizon, in `horizons` order
    /// (`validation` then holds the behaviour cloning's and the sums' segment count).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resolutions: Vec<SkillsValidation>,
    /// Source episodes per task the scripted controller labelled for the skills' DAgger
    /// (rounds × episodes; 0: the skills learned from the demonstrations alone).
    #[serde(default)]
    pub skill_dagger_episodes: u64,
    /// Source episodes per task the scripted controller labelled for the DAgger clone
    /// (`bc_dagger/<task>`, `ppo_bc_dagger`); 0 where there is none.
    #[serde(default)]
    pub bc_dagger_episodes: u64,
}

impl SkillsMeta {
    /// What a run of `algo` on these skills learned from beyond its own env steps, as the
    /// benchmark tables name it: the demonstrations, and any source episodes an expert
    /// labelled (privileged, interactive supervision).
    pub fn provenance(&self, algo: crate::registry::Algo) -> String {
        use crate::registry::LearnsFrom;
        let dataset = &self.dataset;
        match algo.info().learns_from {
            LearnsFrom::Clone => format!("BC on the {dataset} demonstrations"),
            LearnsFrom::DaggerClone => format!(
                "BC on the {dataset} demonstrations + DAgger: {} source episodes labelled by the scripted controller",
                self.bc_dagger_episodes
            ),
            LearnsFrom::CloneAndDemos => format!("BC on the {dataset} demonstrations, and a BC term on them"),
            LearnsFrom::Skills | LearnsFrom::EnvSteps if self.skill_dagger_episodes > 0 => format!(
                "skills from the {dataset} demonstrations + the skills' DAgger: {} source episodes per task labelled by the scripted controller",
                self.skill_dagger_episodes
            ),
            LearnsFrom::Skills | LearnsFrom::EnvSteps => format!("skills from the {dataset} demonstrations"),
        }
    }

    /// Whether the file holds skills of several horizons.
    pub fn is_multires(&self) -> bool {
        !self.horizons.is_empty()
    }

    /// The horizons of the file's skill libraries: `horizons`, or `[horizon]`.
    pub fn skill_horizons(&self) -> Vec<usize> {
        if self.is_multires() { self.horizons.clone() } else { vec![self.horizon] }
    }

    /// The decoder and prior sections of resolution `index` (of [`SkillsMeta::skill_horizons`]).
    pub fn sections_of(&self, index: usize) -> (String, String) {
        if self.is_multires() {
            let h = self.horizons[index];
            (format!("decoder/h{h}"), format!("prior/h{h}"))
        } else {
            ("decoder".into(), "prior".into())
        }
    }

    /// Whether a run of `algo` can use these skills: the multi-resolution algos need
    /// several horizons, every other skill-based algo one.
    /// (`ppo_bc` reads only its behaviour-cloned policy, which every file holds.)
    pub fn serves(&self, algo: crate::registry::Algo) -> Result<(), String> {
        if algo.family() == crate::registry::Family::Flat {
            return Ok(());
        }
        match (algo.is_multires(), self.is_multires()) {
            (true, false) => Err(format!(
                "algo {algo} chooses among skills of several horizons; this file has one (H = {}): make one with `praxis pretrain --horizons 5,10,20`",
                self.horizon
            )),
            (false, true) => Err(format!(
                "algo {algo} runs skills of one horizon; this file has {:?}: make one with `praxis pretrain --horizons 10`",
                self.horizons
            )),
            _ => Ok(()),
        }
    }
}

/// The largest skills file read (the block dataset's is about 3 MiB).
pub const MAX_SKILLS_BYTES: u64 = 256 << 20;

/// A skills file held in memory, checked.
pub struct SkillsFile {
    pub meta: SkillsMeta,
    bytes: Vec<u8>,
}

impl std::fmt::Debug for SkillsFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillsFile").field("meta", &self.meta).field("bytes", &self.bytes.len()).finish()
    }
}

impl SkillsFile {
    /// Encodes meta and sections into the file's bytes.
    pub fn encode(meta: &SkillsMeta, sections: &[(&str, &[u8])]) -> Vec<u8> {
        let meta_json = serde_json::to_vec_pretty(meta).expect("skills meta should serialise");
        let mut all: Vec<(&str, &[u8])> = vec![("meta", &meta_json)];
        all.extend_from_slice(sections);
        let blob = encode_blob(&all);
        let mut out = crc32fast::hash(&blob).to_le_bytes().to_vec();
        out.extend_from_slice(&blob);
        out
    }

    /// Checks the checksum, the blob and the meta of `bytes`.
    pub fn parse(bytes: Vec<u8>) -> Result<Self, String> {
        if bytes.len() < 4 {
            return Err("shorter than its checksum".into());
        }
        let crc = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        if crc32fast::hash(&bytes[4..]) != crc {
            return Err("checksum mismatch (corrupt or truncated)".into());
        }
        let blob = Blob::parse(&bytes[4..]).map_err(|e| e.to_string())?;
        let meta: SkillsMeta =
            serde_json::from_slice(blob.section("meta").map_err(|e| e.to_string())?).map_err(|e| format!("meta: {e}"))?;
        if meta.format != SKILLS_FORMAT {
            return Err(format!("format {:?}, expected {SKILLS_FORMAT:?} (re-run `praxis pretrain`)", meta.format));
        }
        if meta.horizon == 0 || meta.horizon > 1024 || meta.latent_dim == 0 || meta.latent_dim > 256 || meta.act_dim == 0 {
            return Err(format!("meta: horizon {} latent_dim {} act_dim {} out of range", meta.horizon, meta.latent_dim, meta.act_dim));
        }
        if meta.is_multires() {
            let ascending = meta.horizons.windows(2).all(|w| w[0] < w[1]);
            if meta.horizons.len() < 2
                || meta.horizons.len() > 8
                || !ascending
                || meta.horizons[0] == 0
                || meta.horizons.last() != Some(&meta.horizon)
                || meta.resolutions.len() != meta.horizons.len()
            {
                return Err(format!(
                    "meta: horizons {:?} (with {} validations) must be 2 to 8 ascending horizons ending at horizon {}",
                    meta.horizons,
                    meta.resolutions.len(),
                    meta.horizon
                ));
            }
        }
        Ok(Self { meta, bytes })
    }

    /// Reads and checks the file at `path`.
    ///
    /// Only a regular file of at most [`MAX_SKILLS_BYTES`] is read: a special file
    /// (`/dev/zero`, a FIFO) or a huge one is refused before anything is read, and no more
    /// than the cap is ever read should the file grow meanwhile.
    pub fn read(path: &Path) -> Result<Self, String> {
        use std::io::Read;
        use std::os::unix::fs::OpenOptionsExt;
        let fail = |e: String| format!("{}: {e}", path.display());
        // Non-blocking, so a FIFO is refused rather than waited on (regular files ignore it).
        let file = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path).map_err(|e| fail(e.to_string()))?;
        let meta = file.metadata().map_err(|e| fail(e.to_string()))?;
        if !meta.is_file() {
            return Err(fail("not a regular file".into()));
        }
        if meta.len() > MAX_SKILLS_BYTES {
            return Err(fail(format!("{} bytes: a skills file is at most {MAX_SKILLS_BYTES}", meta.len())));
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        file.take(MAX_SKILLS_BYTES + 1).read_to_end(&mut bytes).map_err(|e| fail(e.to_string()))?;
        if bytes.len() as u64 > MAX_SKILLS_BYTES {
            return Err(fail(format!("grew past {MAX_SKILLS_BYTES} bytes while read")));
        }
        Self::parse(bytes).map_err(fail)
    }

    /// The file's bytes, as read and checked.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }

    /// Section `name`'s bytes.
    pub fn section(&self, name: &str) -> Result<&[u8], String> {
        let blob = Blob::parse(&self.bytes[4..]).map_err(|e| e.to_string())?;
        blob.section(name).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> SkillsMeta {
        SkillsMeta {
            format: SKILLS_FORMAT.into(),
            dataset: "block".into(),
            dataset_crc32: 7,
            obs_dim: 25,
            act_dim: 4,
            horizon: 10,
            latent_dim: 4,
            hidden: 128,
            encoder_hidden: 128,
            tasks: vec!["slippery_push".into()],
            train_steps: 1,
            beta: 1e-4,
            validation: SkillsValidation::default(),
            horizons: Vec::new(),
            resolutions: Vec::new(),
            skill_dagger_episodes: 0,
            bc_dagger_episodes: 0,
        }
    }

    #[test]
    fn provenance_names_the_demonstrations_and_every_labelled_episode() {
        use crate::registry::Algo;
        let offline = meta();
        assert_eq!(offline.provenance(Algo::Dsr), "skills from the block demonstrations");
        assert_eq!(offline.provenance(Algo::PpoBc), "BC on the block demonstrations");
        let labelled = SkillsMeta { skill_dagger_episodes: 400, bc_dagger_episodes: 400, ..meta() };
        assert!(
            labelled
                .provenance(Algo::NoRefinement)
                .ends_with("the skills' DAgger: 400 source episodes per task labelled by the scripted controller")
        );
        assert!(labelled.provenance(Algo::PpoBcDagger).contains("DAgger: 400 source episodes"));
    }

    #[test]
    fn skills_files_round_trip_and_corruption_is_refused() {
        let bytes = SkillsFile::encode(&meta(), &[("decoder", b"weights")]);
        let file = SkillsFile::parse(bytes.clone()).unwrap();
        assert_eq!(file.meta, meta());
        assert_eq!(file.section("decoder").unwrap(), b"weights");
        assert!(file.section("encoder").is_err());
        for cut in [0, 3, 4, bytes.len() / 2, bytes.len() - 1] {
            assert!(SkillsFile::parse(bytes[..cut].to_vec()).is_err(), "cut at {cut}");
        }
        let mut flipped = bytes.clone();
        flipped[20] ^= 1;
        assert!(SkillsFile::parse(flipped).unwrap_err().contains("checksum"));
        let old = SkillsFile::encode(&SkillsMeta { format: "praxis-skills-0".into(), ..meta() }, &[]);
        assert!(SkillsFile::parse(old).unwrap_err().contains("format"));
    }

    #[test]
    fn multi_resolution_meta_is_checked_and_serves_only_the_multires_algos() {
        use crate::registry::Algo;
        let one = meta();
        assert!(!serde_json::to_string(&one).unwrap().contains("horizons"), "one-resolution meta is written as before");
        let multi = SkillsMeta { horizon: 20, horizons: vec![5, 10, 20], resolutions: vec![SkillsValidation::default(); 3], ..meta() };
        let file = SkillsFile::parse(SkillsFile::encode(&multi, &[])).unwrap();
        assert_eq!(file.meta.skill_horizons(), [5, 10, 20]);
        assert_eq!(file.meta.sections_of(1), ("decoder/h10".to_string(), "prior/h10".to_string()));
        assert_eq!(one.skill_horizons(), [10]);
        assert_eq!(one.sections_of(0).0, "decoder");
        assert!(multi.serves(Algo::Multires).is_ok() && one.serves(Algo::Dsr).is_ok());
        assert!(multi.serves(Algo::Dsr).unwrap_err().contains("--horizons 10"));
        assert!(multi.serves(Algo::Hippo).is_err() && multi.serves(Algo::PpoBc).is_ok());
        assert!(one.serves(Algo::MultiresDsr).unwrap_err().contains("--horizons 5,10,20"));
        for bad in [
            SkillsMeta { horizons: vec![5, 20, 10], ..multi.clone() },
            SkillsMeta { horizons: vec![20], resolutions: vec![SkillsValidation::default()], ..multi.clone() },
            SkillsMeta { horizons: vec![5, 10], ..multi.clone() },
            SkillsMeta { resolutions: Vec::new(), ..multi.clone() },
        ] {
            assert!(SkillsFile::parse(SkillsFile::encode(&bad, &[])).unwrap_err().contains("horizons"), "{:?}", bad.horizons);
        }
    }

    #[test]
    fn only_a_regular_file_under_the_cap_is_read() {
        let err = SkillsFile::read(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(err, "/dev/zero: not a regular file");
        let dir = std::env::temp_dir().join(format!("praxis-skills-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.bin");
        std::fs::File::create(&big).unwrap().set_len(MAX_SKILLS_BYTES + 1).unwrap();
        let err = SkillsFile::read(&big).unwrap_err();
        assert!(err.ends_with(&format!("{} bytes: a skills file is at most {MAX_SKILLS_BYTES}", MAX_SKILLS_BYTES + 1)), "{err}");
        assert!(SkillsFile::read(&dir).unwrap_err().contains("not a regular file"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
