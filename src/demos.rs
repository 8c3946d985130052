//! `praxis demos`: demonstration datasets generated in parallel by worker processes,
//! cached by content so an identical second request is instant.
//!
//! A dataset lives in `<cache>/datasets/<dataset>-<episodes>-<seed>-<key>/` as
//! `demos.safetensors` (see `praxis_actor::demos`) and `manifest.json`; the key hashes
//! the format version, dataset, episode count and seed. The manifest records the data
//! file's CRC-32, so a corrupted cache entry is detected, reported and regenerated.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, bail};
use clap::Args;
use praxis_actor::demos::{DEMO_FORMAT, DemoFile, Episode, episode_seed, record_episode, scene_of, to_safetensors};
use praxis_proto::config::Dataset;
use serde_json::json;

#[derive(Debug, Args, Clone)]
pub struct DemosArgs {
    /// Which dataset: block (slippery_push, table_cleanup, pyramid_stack) or hook.
    #[arg(long, default_value = "block")]
    pub dataset: Dataset,
    /// Episodes to record (the paper's scale is 40000).
    #[arg(long, default_value_t = EPISODES)]
    pub episodes: u64,
    /// Seed of the episodes' envs and noise (`praxis pretrain` also trains with it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker processes (default: available cores).
    #[arg(long)]
    pub workers: Option<u32>,
    /// Cache folder of datasets and skills.
    #[arg(long, default_value = ".praxis-cache")]
    pub cache_dir: PathBuf,
}

#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[arg(long)]
    pub dataset: Dataset,
    #[arg(long)]
    pub seed: u64,
    /// First episode index of this worker's share; it records every `stride`-th after it.
    #[arg(long)]
    pub first: u64,
    #[arg(long)]
    pub stride: u64,
    #[arg(long)]
    pub episodes: u64,
    #[arg(long)]
    pub out: PathBuf,
}

/// Where a dataset of these parameters is cached.
/// Episodes of a dataset unless told otherwise: as many as each of the DSR paper's
/// (ReSkill's `fetch_block_40000` and `fetch_hook_40000`). The tests make their own small
/// datasets; the fresh-seed records' skills came from 600.
pub const EPISODES: u64 = 40_000;

/// The episode count of the dataset in the cache `cache_dir` whose data file has CRC-32
/// `data_crc32`, read from its manifest; `None` where the cache holds none.
pub fn episodes_of(cache_dir: &Path, data_crc32: u32) -> Option<u64> {
    std::fs::read_dir(cache_dir.join("datasets")).ok()?.filter_map(Result::ok).find_map(|entry| {
        let text = std::fs::read_to_string(entry.path().join("manifest.json")).ok()?;
        let manifest: serde_json::Value = serde_json::from_str(&text).ok()?;
        (manifest["data_crc32"].as_u64() == Some(u64::from(data_crc32))).then(|| manifest["episodes"].as_u64()).flatten()
    })
}

pub fn dataset_dir(cache_dir: &Path, dataset: Dataset, episodes: u64, seed: u64) -> PathBuf {
    let key = crc32fast::hash(format!("{DEMO_FORMAT}|{}|{episodes}|{seed}", dataset.name()).as_bytes());
    cache_dir.join("datasets").join(format!("{}-{episodes}-{seed}-{key:08x}", dataset.name()))
}

/// A cached dataset whose file matches its manifest, if there is one.
fn cached(dir: &Path) -> anyhow::Result<Option<serde_json::Value>> {
    let manifest_path = dir.join("manifest.json");
    let Ok(text) = std::fs::read_to_string(&manifest_path) else { return Ok(None) };
    let manifest: serde_json::Value = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("cache: {}: unreadable manifest ({e}); regenerating", manifest_path.display());
            return Ok(None);
        }
    };
    let data = match std::fs::read(dir.join("demos.safetensors")) {
        Ok(data) => data,
        Err(e) => {
            eprintln!("cache: {}: {e}; regenerating", dir.display());
            return Ok(None);
        }
    };
    if manifest["data_crc32"].as_u64() != Some(u64::from(crc32fast::hash(&data))) {
        eprintln!("cache: {}: the data file does not match its manifest (corrupt or truncated); regenerating", dir.display());
        return Ok(None);
    }
    Ok(Some(manifest))
}

/// `praxis demos`: returns the dataset file.
pub fn run(args: DemosArgs) -> anyhow::Result<PathBuf> {
    let dataset = args.dataset;
    if args.episodes == 0 {
        bail!("--episodes 0: at least one episode");
    }
    let dir = dataset_dir(&args.cache_dir, dataset, args.episodes, args.seed);
    let data_path = dir.join("demos.safetensors");
    if let Some(manifest) = cached(&dir)? {
        let rate = manifest["success_rate"].as_f64().unwrap_or(f64::NAN);
        println!("cached: {} ({} episodes, success rate {rate:.3})", data_path.display(), manifest["episodes"]);
        return Ok(data_path);
    }
    let workers = u64::from(args.workers.unwrap_or_else(praxis_coordinator::spec::available_cores).max(1)).min(args.episodes);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let exe = std::env::current_exe()?;
    let bar = std::sync::Arc::new(crate::progress::Progress::new("demos"));
    bar.update(&format!("{} episodes on {workers} workers", dataset.name()), 0, args.episodes, None);
    let mut children = Vec::new();
    for worker in 0..workers {
        let part = dir.join(format!("part-{worker}.safetensors"));
        let child = Command::new(&exe)
            .args(["demos-worker", "--dataset", dataset.name()])
            .args(["--seed", &args.seed.to_string(), "--first", &worker.to_string(), "--stride", &workers.to_string()])
            .args(["--episodes", &args.episodes.to_string(), "--out"])
            .arg(&part)
            .stdout(Stdio::piped())
            .spawn()
            .context("starting a demos worker")?;
        children.push((child, part));
    }
    let readers: Vec<_> = children
        .iter_mut()
        .map(|(child, _)| {
            let stdout = child.stdout.take().expect("piped stdout");
            let bar = bar.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    if line.starts_with("episode") {
                        bar.inc();
                    }
                }
            })
        })
        .collect();
    for reader in readers {
        let _ = reader.join();
    }
    let mut parts = Vec::new();
    for (mut child, part) in children {
        let status = child.wait()?;
        if !status.success() {
            bail!("a demos worker failed ({status})");
        }
        parts.push(DemoFile::load(&part)?);
    }
    bar.finish();
    // Interleave the workers' shares back into episode order: worker w holds w, w + W, ...
    let mut episodes = Vec::with_capacity(args.episodes as usize);
    for index in 0..args.episodes {
        let part = &parts[(index % workers) as usize];
        let local = (index / workers) as usize;
        let start = if local == 0 { 0 } else { part.episode_ends[local - 1] as usize };
        let end = part.episode_ends[local] as usize;
        episodes.push(Episode {
            task: scene_of(dataset, index),
            seed: part.seed[local],
            success: part.success[local] == 1,
            obs: part.obs[start * part.obs_dim..end * part.obs_dim].to_vec(),
            actions: part.actions[start * 4..end * 4].to_vec(),
        });
    }
    let bytes = to_safetensors(dataset, &episodes);
    std::fs::write(&data_path, &bytes).with_context(|| format!("writing {}", data_path.display()))?;
    for worker in 0..workers {
        let _ = std::fs::remove_file(dir.join(format!("part-{worker}.safetensors")));
    }
    let successes = episodes.iter().filter(|e| e.success).count();
    let mut per_task = serde_json::Map::new();
    for task in dataset.tasks() {
        let of_task: Vec<&Episode> = episodes.iter().filter(|e| e.task == task).collect();
        let rate = of_task.iter().filter(|e| e.success).count() as f64 / of_task.len().max(1) as f64;
        per_task.insert(task.name().into(), json!({"episodes": of_task.len(), "success_rate": rate}));
    }
    let manifest = json!({
        "format": DEMO_FORMAT,
        "dataset": dataset.name(),
        "tasks": dataset.tasks().iter().map(|t| t.name()).collect::<Vec<_>>(),
        "variant": "source",
        "seed": args.seed,
        "episodes": args.episodes,
        "steps": episodes.iter().map(|e| e.actions.len() / 4).sum::<usize>(),
        "successes": successes,
        "success_rate": successes as f64 / episodes.len() as f64,
        "per_task": per_task,
        "obs_dim": dataset.obs_dim(),
        "act_dim": 4,
        "workers": workers,
        "data_file": "demos.safetensors",
        "data_crc32": crc32fast::hash(&bytes),
    });
    std::fs::write(dir.join("manifest.json"), serde_json::to_vec_pretty(&manifest)?)?;
    println!(
        "wrote {} ({} episodes, success rate {:.3})",
        data_path.display(),
        args.episodes,
        manifest["success_rate"].as_f64().unwrap_or(0.0)
    );
    Ok(data_path)
}

/// `praxis demos-worker`: records its share of episodes into a part file.
pub fn worker(args: WorkerArgs) -> anyhow::Result<()> {
    let dataset = args.dataset;
    if args.stride == 0 {
        bail!("--stride 0: at least 1");
    }
    let mut episodes = Vec::new();
    let mut stdout = std::io::stdout().lock();
    let mut index = args.first;
    while index < args.episodes {
        let episode = record_episode(scene_of(dataset, index), episode_seed(args.seed, index)).map_err(anyhow::Error::msg)?;
        writeln!(stdout, "episode {index} {}", u8::from(episode.success))?;
        stdout.flush()?;
        episodes.push(episode);
        index += args.stride;
    }
    std::fs::write(&args.out, to_safetensors(dataset, &episodes)).with_context(|| format!("writing {}", args.out.display()))?;
    Ok(())
}
