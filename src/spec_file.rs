//! Run specs as TOML files: `praxis train --config run.toml --set ppo.clip=0.1`.
//!
//! A file holds any subset of the run spec's fields (the names of `config.toml` in a run
//! directory: `task`, `variant`, `algo`, `actors` (a number or "auto"),
//! `envs_per_actor`, `epochs`, `steps_per_epoch`, `segment_steps`, `seed`, `run_dir`,
//! `run_id`, and a `[ppo]` table of `learning_rate`, `clip`, `gamma`, `gae_lambda`,
//! `entropy_coef`, `value_coef`, `update_epochs`, `minibatches`, `max_grad_norm`,
//! `target_kl`), `skills` (a file of `praxis pretrain`) and a `[dsr]` table of
//! `skill_objective`, `alpha_max`, `rnd_k`, `rnd_c`, `rnd_rounds`, `rnd_learning_rate`,
//! `reskill_k`, `reskill_c`, `spirl_target_kl`, `spirl_kl_coef`, `high_minibatches`,
//! `low_init_log_std`, `high_target_kl`, `critic_warmup_epochs` (ALGORITHMS.md §2–3). `--set key=value` overrides one (dotted for `ppo.*`), flags override
//! both, and the built-in defaults fill the rest. Unknown fields are all reported
//! together; the values are validated by the coordinator, which names every bad one.
//! The fully resolved spec lands in the run directory as `config.toml`.

use std::path::Path;

use anyhow::{Context, bail};
use praxis_proto::grpc::{DsrOverrides, PpoOverrides, RunSpec};

const TOP_LEVEL: &[&str] = &[
    "task",
    "variant",
    "algo",
    "actors",
    "envs_per_actor",
    "epochs",
    "steps_per_epoch",
    "segment_steps",
    "seed",
    "run_dir",
    "run_id",
    "skills",
    "ppo",
    "dsr",
];
const DSR: &[&str] = &[
    "skill_objective",
    "alpha_max",
    "rnd_k",
    "rnd_c",
    "rnd_rounds",
    "rnd_learning_rate",
    "reskill_k",
    "reskill_c",
    "spirl_target_kl",
    "spirl_kl_coef",
    "high_minibatches",
    "low_init_log_std",
    "high_target_kl",
    "critic_warmup_epochs",
];
const PPO: &[&str] = &[
    "learning_rate",
    "clip",
    "gamma",
    "gae_lambda",
    "entropy_coef",
    "value_coef",
    "update_epochs",
    "minibatches",
    "max_grad_norm",
    "target_kl",
    "hidden",
];

/// Reads `path` (if any), applies the `--set` overrides, and returns the spec, with every
/// unknown field and every malformed override reported together.
pub fn load(path: Option<&Path>, sets: &[String]) -> anyhow::Result<RunSpec> {
    let mut table = match path {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            text.parse::<toml::Table>().with_context(|| format!("{}: not valid TOML", path.display()))?
        }
        None => toml::Table::new(),
    };
    let mut problems = Vec::new();
    for set in sets {
        let Some((key, value)) = set.split_once('=') else {
            problems.push(format!("--set {set:?}: expected key=value"));
            continue;
        };
        let value = format!("v = {value}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        let parts: Vec<&str> = key.trim().split('.').collect();
        if let Err(problem) = insert_path(&mut table, &parts, value) {
            problems.push(format!("--set {key}: {problem}"));
        }
    }
    let source = path.map_or("--set".to_string(), |p| p.display().to_string());
    for key in table.keys() {
        if !TOP_LEVEL.contains(&key.as_str()) {
            problems.push(format!("{source}: unknown field `{key}` (known: {})", TOP_LEVEL.join(", ")));
        }
    }
    for (name, known) in [("ppo", PPO), ("dsr", DSR)] {
        match table.get(name).map(toml::Value::as_table) {
            None => {}
            Some(Some(sub)) => {
                for key in sub.keys().filter(|k| !known.contains(&k.as_str())) {
                    problems.push(format!("{source}: unknown field `{name}.{key}` (known: {})", known.join(", ")));
                }
            }
            Some(None) => problems.push(format!("{source}: `{name}` must be a table")),
        }
    }
    let mut spec = RunSpec::default();
    let text = |key: &str, problems: &mut Vec<String>| -> String {
        match table.get(key) {
            None => String::new(),
            Some(toml::Value::String(s)) => s.clone(),
            Some(other) => {
                problems.push(format!("{key} = {other}: expected a string"));
                String::new()
            }
        }
    };
    spec.task = text("task", &mut problems);
    spec.variant = text("variant", &mut problems);
    spec.algo = text("algo", &mut problems);
    spec.run_dir = text("run_dir", &mut problems);
    spec.run_id = text("run_id", &mut problems);
    spec.skills = text("skills", &mut problems);
    let number = |table: &toml::Table, key: &str, prefix: &str, problems: &mut Vec<String>| -> Option<i64> {
        match table.get(key) {
            None => None,
            Some(toml::Value::Integer(n)) if *n > 0 => Some(*n),
            Some(other) => {
                problems.push(format!("{prefix}{key} = {other}: expected a positive integer"));
                None
            }
        }
    };
    spec.actors = match table.get("actors") {
        Some(toml::Value::String(s)) if s == "auto" => 0,
        _ => number(&table, "actors", "", &mut problems).map_or(0, |n| n.min(u32::MAX as i64) as u32),
    };
    let small = |n: Option<i64>| n.map_or(0, |n| n.min(u32::MAX as i64) as u32);
    spec.envs_per_actor = small(number(&table, "envs_per_actor", "", &mut problems));
    spec.epochs = small(number(&table, "epochs", "", &mut problems));
    spec.segment_steps = small(number(&table, "segment_steps", "", &mut problems));
    spec.steps_per_epoch = number(&table, "steps_per_epoch", "", &mut problems).map_or(0, |n| n as u64);
    spec.seed = match table.get("seed") {
        None => 1,
        Some(toml::Value::Integer(n)) if *n >= 0 => *n as u64,
        Some(other) => {
            problems.push(format!("seed = {other}: expected a non-negative integer"));
            1
        }
    };
    // A number of a `[ppo]` / `[dsr]` table: a float, or an integer taken as one.
    let number_f64 = |table: &toml::Table, key: &str, prefix: &str, problems: &mut Vec<String>| match table.get(key) {
        None => None,
        Some(toml::Value::Float(f)) => Some(*f),
        Some(toml::Value::Integer(n)) => Some(*n as f64),
        Some(other) => {
            problems.push(format!("{prefix}{key} = {other}: expected a number"));
            None
        }
    };
    if let Some(ppo) = table.get("ppo").and_then(toml::Value::as_table) {
        let float = |key: &str, problems: &mut Vec<String>| number_f64(ppo, key, "ppo.", problems);
        let mut overrides = PpoOverrides {
            learning_rate: float("learning_rate", &mut problems),
            clip: float("clip", &mut problems),
            gamma: float("gamma", &mut problems),
            gae_lambda: float("gae_lambda", &mut problems),
            entropy_coef: float("entropy_coef", &mut problems),
            value_coef: float("value_coef", &mut problems),
            max_grad_norm: float("max_grad_norm", &mut problems),
            target_kl: float("target_kl", &mut problems),
            ..Default::default()
        };
        overrides.update_epochs = number(ppo, "update_epochs", "ppo.", &mut problems).map(|n| n as u32);
        overrides.minibatches = number(ppo, "minibatches", "ppo.", &mut problems).map(|n| n as u32);
        if ppo.contains_key("hidden") {
            problems.push("ppo.hidden: the network width is fixed by the algorithm's defaults in this version".into());
        }
        spec.ppo = Some(overrides);
    }
    if let Some(dsr) = table.get("dsr").and_then(toml::Value::as_table) {
        let float = |key: &str, problems: &mut Vec<String>| number_f64(dsr, key, "dsr.", problems);
        let skill_objective = match dsr.get("skill_objective") {
            None => None,
            Some(toml::Value::String(s)) => Some(s.clone()),
            Some(other) => {
                problems.push(format!("dsr.skill_objective = {other}: expected a string"));
                None
            }
        };
        let mut overrides = DsrOverrides {
            skill_objective,
            alpha_max: float("alpha_max", &mut problems),
            rnd_k: float("rnd_k", &mut problems),
            rnd_c: float("rnd_c", &mut problems),
            rnd_learning_rate: float("rnd_learning_rate", &mut problems),
            reskill_k: float("reskill_k", &mut problems),
            reskill_c: float("reskill_c", &mut problems),
            spirl_target_kl: float("spirl_target_kl", &mut problems),
            spirl_kl_coef: float("spirl_kl_coef", &mut problems),
            low_init_log_std: float("low_init_log_std", &mut problems),
            high_target_kl: float("high_target_kl", &mut problems),
            ..Default::default()
        };
        overrides.rnd_rounds = number(dsr, "rnd_rounds", "dsr.", &mut problems).map(|n| n as u32);
        overrides.high_minibatches = number(dsr, "high_minibatches", "dsr.", &mut problems).map(|n| n as u32);
        overrides.critic_warmup_epochs = number(dsr, "critic_warmup_epochs", "dsr.", &mut problems).map(|n| n as u32);
        spec.dsr = Some(overrides);
    }
    if !problems.is_empty() {
        bail!("invalid run spec:\n  {}", problems.join("\n  "));
    }
    Ok(spec)
}

/// Sets `parts` (a dotted path) in `table` to `value`, creating tables on the way.
fn insert_path(table: &mut toml::Table, parts: &[&str], value: toml::Value) -> Result<(), String> {
    match parts {
        [] => Err("empty key".into()),
        [last] => {
            table.insert(last.to_string(), value);
            Ok(())
        }
        [first, rest @ ..] => match table.entry(first.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new())) {
            toml::Value::Table(inner) => insert_path(inner, rest, value),
            _ => Err(format!("{first} is not a table")),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_and_overrides_make_a_spec() {
        let dir = std::env::temp_dir().join(format!("praxis-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.toml");
        std::fs::write(&path, "task = \"slippery_push\"\nactors = \"auto\"\nepochs = 3\n[ppo]\nclip = 0.3\n").unwrap();
        let spec = load(
            Some(&path),
            &["ppo.clip=0.1".into(), "epochs=5".into(), "variant=downstream".into(), "dsr.rnd_c=0.5".into(), "skills=s.bin".into()],
        )
        .unwrap();
        assert_eq!(spec.dsr.unwrap().rnd_c, Some(0.5));
        assert_eq!(spec.skills, "s.bin");
        assert_eq!(spec.task, "slippery_push");
        assert_eq!(spec.variant, "downstream");
        assert_eq!((spec.actors, spec.epochs), (0, 5));
        assert_eq!(spec.ppo.unwrap().clip, Some(0.1));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn every_unknown_or_mistyped_field_is_reported_together() {
        let error =
            load(None, &["sede=2".into(), "ppo.clpi=0.1".into(), "epochs=-1".into(), "task=3".into(), "oops".into(), "dsr.k=1".into()])
                .unwrap_err()
                .to_string();
        for needle in ["`sede`", "`ppo.clpi`", "epochs = -1", "task = 3", "\"oops\"", "`dsr.k`"] {
            assert!(error.contains(needle), "{needle} missing from: {error}");
        }
    }
}
