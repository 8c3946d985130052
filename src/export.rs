//! `praxis export RUN_DIR --onnx OUT`: a checkpoint's policy as an ONNX model that
//! onnxruntime, a robot stack or a notebook runs without Praxis (docs/gymnasium.md).
//!
//! A flat Gaussian policy is one graph: the raw observation, normalised with the
//! statistics the policy was published with (and clipped, as the actors do), through the
//! mean MLP to `action_mean`, and the state-independent `action_log_std`. The model's
//! metadata names the task, the run, the checkpoint and the layouts. `--probe N` also
//! writes N observations of the run's task and the checkpoint's own deterministic actions
//! on them, so any runtime can check an export against Praxis.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use praxis_policy::checkpoint::{self, CheckpointPolicy};
use praxis_proto::config::RunConfig;
use praxis_proto::weights::Blob;

use crate::onnx::{Dim, Graph};

/// The most probe observations one export writes.
pub const MAX_PROBE: usize = 100_000;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The run's folder.
    pub run_dir: PathBuf,
    /// A checkpoint folder of the run [default: checkpoints/latest].
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// The ONNX model to write.
    #[arg(long, value_name = "OUT")]
    pub onnx: PathBuf,
    /// Also write N observations (the checkpoint acting deterministically on the run's
    /// task from episode seed 1) and its actions on them to `<OUT stem>.probe.safetensors`.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub probe: usize,
}

/// What kind of policy a weight blob holds, by its sections (as `frozen::from_blob` reads it).
fn policy_kind(blob: &Blob<'_>) -> &'static str {
    if blob.section("hier").is_ok() {
        "skill-based (hier)"
    } else if blob.section("hippo").is_ok() {
        "hippo"
    } else if blob.section("squashed").is_ok() {
        "squashed (sac)"
    } else {
        "flat"
    }
}

pub fn export(args: ExportArgs) -> anyhow::Result<()> {
    if args.probe > MAX_PROBE {
        bail!("--probe {}: at most {MAX_PROBE}", args.probe);
    }
    let config = RunConfig::load(&args.run_dir).map_err(anyhow::Error::msg)?;
    let dir = match &args.checkpoint {
        Some(dir) => dir.clone(),
        None => checkpoint::latest(&config.run_dir).with_context(|| format!("run {}: no checkpoint", config.run_id))?,
    };
    let path = dir.join(checkpoint::POLICY_FILE);
    let bytes = std::fs::read(&path).with_context(|| path.display().to_string())?;
    let blob = Blob::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let kind = policy_kind(&blob);
    if kind != "flat" {
        bail!("{}: a {kind} policy; praxis export writes flat Gaussian policies (ppo, ppo_bc, dapg and their kin) so far", path.display());
    }
    let state = checkpoint::read_state(&dir).with_context(|| dir.join("state.json").display().to_string())?;
    let model = flat_model(&config, &blob, state.epoch)?;
    std::fs::write(&args.onnx, &model).with_context(|| args.onnx.display().to_string())?;
    println!("wrote {} ({} bytes): flat policy of run {} epoch {}", args.onnx.display(), model.len(), config.run_id, state.epoch);
    if args.probe > 0 {
        let out = probe_path(&args.onnx);
        std::fs::write(&out, probe(&config, &dir, args.probe)?).with_context(|| out.display().to_string())?;
        println!("wrote {} ({} observations and the checkpoint's actions on them)", out.display(), args.probe);
    }
    Ok(())
}

/// `<dir>/<stem>.probe.safetensors` beside the model `<dir>/<stem>.onnx`.
pub fn probe_path(model: &std::path::Path) -> PathBuf {
    let stem = model.file_stem().map_or_else(|| "model".into(), |s| s.to_string_lossy().into_owned());
    model.with_file_name(format!("{stem}.probe.safetensors"))
}

/// The ONNX model of a flat policy's blob.
fn flat_model(config: &RunConfig, blob: &Blob<'_>, epoch: u32) -> anyhow::Result<Vec<u8>> {
    let info = config.task_info();
    let (od, ad) = (info.obs_dim, info.act_dim);
    let normaliser =
        praxis_policy::norm::ObsNormaliser::from_bytes(blob.section("obs_norm")?, od).map_err(|e| anyhow::anyhow!("obs_norm: {e}"))?;
    let mut policy = praxis_policy::nets::InferencePolicy::with_widths(od, ad, config.policy_widths());
    policy.load(blob.section("policy")?).map_err(|e| anyhow::anyhow!("policy: {e}"))?;
    let mut g = Graph::new("praxis_flat_policy");
    g.input("obs", &[Dim::Named("batch"), Dim::Fixed(od)]);
    // The actors' normalisation: (x − mean) / √(var + 1e-8), clipped to ±OBS_CLIP.
    let mean: Vec<f32> = normaliser.mean.iter().map(|&m| m as f32).collect();
    let inv_std: Vec<f32> = normaliser.var.iter().map(|&v| (1.0 / (v + 1e-8).sqrt()) as f32).collect();
    let clip = praxis_policy::norm::OBS_CLIP;
    g.constant("obs_mean", &[od], &mean);
    g.constant("obs_inv_std", &[od], &inv_std);
    g.constant("obs_clip_low", &[], &[-clip]);
    g.constant("obs_clip_high", &[], &[clip]);
    g.node("Sub", &["obs", "obs_mean"], "obs_centred", &[], &[]);
    g.node("Mul", &["obs_centred", "obs_inv_std"], "obs_scaled", &[], &[]);
    g.node("Clip", &["obs_scaled", "obs_clip_low", "obs_clip_high"], "obs_normalised", &[], &[]);
    let mut x = "obs_normalised".to_string();
    for (i, (weight, shape, bias)) in mean_layers(&policy).iter().enumerate() {
        let (w, b, y) = (format!("mean.l{i}.weight"), format!("mean.l{i}.bias"), format!("mean.l{i}"));
        g.constant(&w, shape, weight);
        g.constant(&b, &[shape[1]], bias);
        let last = i == 2;
        let pre = if last { "action_mean".to_string() } else { format!("{y}.linear") };
        g.node("Gemm", &[&x, &w, &b], &pre, &[], &[]);
        if !last {
            g.node("Tanh", &[&pre], &y, &[], &[]);
            x = y;
        }
    }
    g.constant("log_std", &[ad], policy.log_std());
    g.node("Identity", &["log_std"], "action_log_std", &[], &[]);
    g.output("action_mean", &[Dim::Named("batch"), Dim::Fixed(ad)]);
    g.output("action_log_std", &[Dim::Fixed(ad)]);
    let metadata: Vec<(String, String)> = [
        ("praxis.kind", "flat".to_string()),
        ("praxis.task", config.task.to_string()),
        ("praxis.variant", config.variant.to_string()),
        ("praxis.algo", config.algo.to_string()),
        ("praxis.run_id", config.run_id.to_string()),
        ("praxis.epoch", epoch.to_string()),
        ("praxis.obs_dim", od.to_string()),
        ("praxis.act_dim", ad.to_string()),
        ("praxis.inputs", "obs: the env's raw observation [batch, obs_dim], normalised inside the graph".to_string()),
        (
            "praxis.outputs",
            "action_mean [batch, act_dim] (the deterministic action), action_log_std [act_dim] (a ~ N(mean, exp(log_std)²))".to_string(),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    Ok(g.model("A Praxis policy: the raw observation in, the action's Gaussian out (see the praxis.* metadata).", &metadata))
}

/// The mean network's layers, input first: (weight `[in, out]` row-major, its shape, bias),
/// y = x · W + b (burn's layout, which is Gemm's without transposes), tanh between them.
fn mean_layers(policy: &praxis_policy::nets::InferencePolicy) -> [(Vec<f32>, [usize; 2], Vec<f32>); 3] {
    use praxis_policy::nets::to_vec;
    let mlp = &policy.policy.mean;
    [&mlp.l1, &mlp.l2, &mlp.out].map(|layer| {
        let [rows, cols] = layer.weight.val().dims();
        let bias = layer.bias.as_ref().map_or_else(|| vec![0.0; cols], |b| to_vec(b.val()));
        (to_vec(layer.weight.val()), [rows, cols], bias)
    })
}

/// `n` observations of the run's task under the checkpoint's deterministic actions (from
/// episode seed 1, each episode's end followed by the env's next), and those actions.
fn probe(config: &RunConfig, dir: &std::path::Path, n: usize) -> anyhow::Result<Vec<u8>> {
    use praxis_actor::safetensors::{TensorBytes, write};
    let info = config.task_info();
    let mut policy = CheckpointPolicy::load(dir, info.obs_dim, info.act_dim, config.policy_widths(), config.segment_steps as usize)
        .map_err(anyhow::Error::msg)?;
    let mut env = praxis_actor::tasks::make_env_with(config.task, config.variant, &config.env, 1).map_err(anyhow::Error::msg)?;
    let mut obs = vec![0.0; info.obs_dim];
    env.reset(&mut obs);
    let (mut observations, mut actions) = (Vec::with_capacity(n * info.obs_dim), Vec::with_capacity(n * info.act_dim));
    for _ in 0..n {
        let action = policy.act(&obs);
        observations.extend_from_slice(&obs);
        actions.extend_from_slice(&action);
        if env.step(&action, &mut obs)?.ended() {
            env.reset(&mut obs);
            policy.reset();
        }
    }
    let tensors = BTreeMap::from([
        ("obs".to_string(), TensorBytes::f32(vec![n, info.obs_dim], &observations)),
        ("actions".to_string(), TensorBytes::f32(vec![n, info.act_dim], &actions)),
    ]);
    let metadata = BTreeMap::from([("run_id".to_string(), config.run_id.to_string()), ("task".to_string(), config.task.to_string())]);
    write(&tensors, &metadata).map_err(|e| anyhow::anyhow!("probe: {e}"))
}
