//! `praxis bench gym`: Praxis's tasks as Gymnasium envs (`praxis_envs`) against
//! gymnasium-robotics' FetchPush-v4, env steps per second in one run (`bench/gym_envs.py`).

use super::*;

/// gymnasium-robotics 1.4 sets joints by a MuJoCo joint-type check that MuJoCo 3.3 and
/// later fail; 3.2.7 is the last it runs on.
const PEERS: &[(&str, &str)] = &[("mujoco==3.2.7", "mujoco"), ("gymnasium-robotics>=1.4", "gymnasium_robotics"), ("numpy", "numpy")];

pub(super) fn gym(steps: usize, repeats: usize) -> anyhow::Result<()> {
    let python = crate::learn_bench::bench_venv_python("gym", PEERS)?;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    // This checkout's extension, rebuilt on every run so the figures are of this code.
    let status = std::process::Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
        .arg(root.join("clients/envs"))
        .status()
        .context("pip install clients/envs")?;
    if !status.success() {
        bail!("pip install {} failed ({status})", root.join("clients/envs").display());
    }
    let script = root.join("bench/gym_envs.py");
    let status = std::process::Command::new(&python)
        .arg(&script)
        .args(["--steps", &steps.to_string(), "--repeats", &repeats.to_string()])
        .status()
        .with_context(|| script.display().to_string())?;
    if !status.success() {
        bail!("{} failed ({status})", script.display());
    }
    println!("{}", json!({"bench": "gym", "machine": crate::machine::machine()}));
    Ok(())
}
