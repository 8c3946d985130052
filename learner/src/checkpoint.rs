//! Checkpoints: `<run_dir>/checkpoints/epoch-NNNNNN/` with the networks and the optimizer
//! in burnpack, the rest of the learner's state (epoch, step count, RNG state,
//! normalisation statistics) in `state.json`, and the weight blob its actors run next in
//! `policy.blob` (read by `praxis_policy::checkpoint` for evaluation and rendering). A
//! checkpoint is written to a temporary folder and renamed into place, so a crash never
//! leaves a half-written one.

use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;

use crate::nets::{self, ActorCritic};

pub use praxis_policy::checkpoint::{POLICY_FILE, State, latest, read_state};

fn other(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Folder of epoch `epoch`'s checkpoint.
pub fn dir(run_dir: &Path, epoch: u32) -> PathBuf {
    run_dir.join("checkpoints").join(format!("epoch-{epoch:06}"))
}

/// Writes the checkpoint of `state.epoch` and points `checkpoints/latest` at it.
pub fn write(
    run_dir: &Path,
    model: &ActorCritic,
    optimizer: &ModuleOptimizer,
    state: &State,
    policy_blob: &[u8],
) -> std::io::Result<PathBuf> {
    let records = vec![
        ("model".to_string(), nets::to_bytes(model).map_err(other)?),
        ("optimizer".to_string(), optimizer.into_bytes().map_err(|e| other(format!("{e:?}")))?.to_vec()),
    ];
    write_records(run_dir, &records, state, policy_blob)
}

/// Writes named records (`<name>.bpk`), the state and the actors' weight blob as the
/// checkpoint of `state.epoch`.
pub fn write_records(run_dir: &Path, records: &[(String, Vec<u8>)], state: &State, policy_blob: &[u8]) -> std::io::Result<PathBuf> {
    let final_dir = dir(run_dir, state.epoch);
    let tmp_dir = final_dir.with_extension("tmp");
    if tmp_dir.exists() {
        std::fs::remove_dir_all(&tmp_dir)?;
    }
    std::fs::create_dir_all(&tmp_dir)?;
    for (name, bytes) in records {
        std::fs::write(tmp_dir.join(format!("{name}.bpk")), bytes)?;
    }
    std::fs::write(tmp_dir.join("state.json"), serde_json::to_vec_pretty(state).map_err(other)?)?;
    std::fs::write(tmp_dir.join(POLICY_FILE), policy_blob)?;
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir)?;
    }
    std::fs::rename(&tmp_dir, &final_dir)?;
    let latest = run_dir.join("checkpoints").join("latest");
    std::fs::write(&latest, format!("epoch-{:06}\n", state.epoch))?;
    Ok(final_dir)
}

/// Reads a checkpoint's state and loads its networks into `model`.
pub fn read(checkpoint_dir: &Path, model: ActorCritic) -> std::io::Result<(ActorCritic, State)> {
    let state = read_state(checkpoint_dir)?;
    let model = nets::load_bytes(model, &std::fs::read(checkpoint_dir.join("model.bpk"))?).map_err(other)?;
    Ok((model, state))
}

/// Loads the optimizer state a checkpoint holds as `<name>.bpk` into `optimizer` (one of
/// the same kind, freshly initialised).
pub fn read_optimizer(checkpoint_dir: &Path, name: &str, optimizer: ModuleOptimizer) -> std::io::Result<ModuleOptimizer> {
    let path = checkpoint_dir.join(format!("{name}.bpk"));
    let bytes = std::fs::read(&path)?;
    optimizer.from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).map_err(|e| other(format!("{}: {e:?}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::AdamConfig;
    use burn::tensor::Device;

    #[test]
    fn a_checkpoint_reads_back_what_was_written() {
        let run_dir = std::env::temp_dir().join(format!("praxis-ckpt-{}", std::process::id()));
        let device = Device::flex().autodiff();
        device.seed(9);
        let model = ActorCritic::new(3, 2, 8, &device);
        // An optimizer that has taken a step: Adam's moments and step count are non-trivial.
        let grads_of = |model: &ActorCritic| {
            let obs = nets::tensor2(vec![1.0, -2.0, 0.5, 3.0, 0.0, 1.0], 2, 3, &device);
            burn::optim::GradientsParams::from_grads(model.value(obs).square().sum().backward(), model)
        };
        let mut optimizer = AdamConfig::new().init();
        let grads = grads_of(&model);
        let model = optimizer.step(1e-2, model, grads);
        let state = State {
            epoch: 2,
            policy_version: 2,
            total_env_steps: 100,
            rng_state: 77,
            obs_norm_mean: vec![0.0; 3],
            obs_norm_var: vec![1.0; 3],
            obs_norm_count: 5.0,
            hier_epochs: 0,
            spirl_coef: 0.0,
        };
        let written = write(&run_dir, &model, &optimizer, &state, b"blob").unwrap();
        assert_eq!(written, dir(&run_dir, 2));
        let (loaded, loaded_state) = read(&written, ActorCritic::new(3, 2, 8, &device)).unwrap();
        assert_eq!(loaded_state, state);
        assert_eq!(std::fs::read(written.join(POLICY_FILE)).unwrap(), b"blob");
        assert_eq!(nets::to_bytes(&loaded).unwrap(), nets::to_bytes(&model).unwrap());
        // The optimizer reads back as written: its next step is the saved one's, bit for bit,
        // and not a fresh optimizer's (whose first step would differ: no moments yet).
        let mut loaded_optimizer = read_optimizer(&written, "optimizer", AdamConfig::new().init()).unwrap();
        let next = |optimizer: &mut ModuleOptimizer| {
            let grads = grads_of(&loaded);
            nets::to_bytes(&optimizer.step(1e-2, loaded.clone(), grads)).unwrap()
        };
        let after_saved = next(&mut optimizer);
        assert!(after_saved == next(&mut loaded_optimizer), "the restored optimizer steps like the saved one");
        assert!(after_saved != next(&mut AdamConfig::new().init()), "a fresh optimizer steps differently");
        assert_eq!(std::fs::read_to_string(run_dir.join("checkpoints/latest")).unwrap(), "epoch-000002\n");
        std::fs::remove_dir_all(&run_dir).unwrap();
    }
}
