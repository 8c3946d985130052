//! Run specs as TOML files: `praxis train --config run.toml --set ppo.clip=0.1`.
//!
//! A file holds any subset of the run spec's fields (the names of `config.toml` in a run
//! directory): `preset`, `task`, `variant`, `algo`, `actors` (a number or "auto"),
//! `envs_per_actor`, `epochs`, `steps_per_epoch`, `segment_steps`, `seed`, `run_dir`,
//! `run_id`, `skills` (a file of `praxis pretrain`), `learner_threads` (a number or
//! "auto"), `actor_patience_s`, `keep_checkpoints`, `tensorboard_images`, `max_actors`, and
//! one table per section of the run config (`[ppo]`, `[dsr]`, `[hippo]`, …, and `[env]`),
//! which deserialises into the gRPC RunSpec's message of that name
//! (`proto/praxis/v1/control.proto`): one list of the sections and their keys, not a copy.
//! `--set key=value` overrides one (dotted for tables), flags override both, and the
//! built-in defaults fill the rest. Every unknown field, every value of a wrong type and
//! every malformed override is reported together; the values are validated by the
//! coordinator, which names every bad one. The fully resolved spec lands in the run
//! directory as `config.toml`.

use std::num::{NonZeroU32, NonZeroU64};
use std::path::Path;

use anyhow::{Context, bail};
use praxis_proto::config::{Algo, Task, Variant};
use praxis_proto::grpc::RunSpec;
use serde::Deserialize;
use serde::de::DeserializeOwned;

/// A spec file: every field optional (the built-in defaults fill the rest).
#[derive(Debug, Default, Deserialize)]
struct SpecFile {
    /// A named spec of the registry (`main_job`), which fills the names and epochs left out.
    preset: Option<String>,
    task: Option<Task>,
    variant: Option<Variant>,
    algo: Option<Algo>,
    actors: Option<Actors>,
    envs_per_actor: Option<NonZeroU32>,
    epochs: Option<NonZeroU32>,
    steps_per_epoch: Option<NonZeroU64>,
    segment_steps: Option<NonZeroU32>,
    seed: Option<u64>,
    run_dir: Option<String>,
    run_id: Option<String>,
    skills: Option<String>,
    /// Threads of the learner's update: a positive count or `"auto"` (the cores available).
    learner_threads: Option<Actors>,
    /// Seconds the learner waits on an actor without progress, at least (see RunSpec).
    actor_patience_s: Option<f64>,
    /// The newest checkpoints kept (see RunSpec).
    keep_checkpoints: Option<u32>,
    /// Every N-th epoch a rendered episode into TensorBoard (see RunSpec).
    tensorboard_images: Option<u32>,
    /// The most actors of the fleet, actor hosts included (see RunSpec).
    max_actors: Option<u32>,
}

/// Whether a top-level key is a section table: one of the run config's sections, or
/// `[env]`. Those deserialise into the RunSpec's messages themselves.
fn is_section(key: &str) -> bool {
    key == "env" || praxis_proto::config::SECTIONS.contains(&key)
}

/// `actors` and `learner_threads`: a positive count or `"auto"` (the cores available).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(try_from = "toml::Value")]
enum Actors {
    Auto,
    Count(u32),
}

impl TryFrom<toml::Value> for Actors {
    type Error = String;
    fn try_from(value: toml::Value) -> Result<Self, String> {
        match value {
            toml::Value::String(s) if s == "auto" => Ok(Self::Auto),
            toml::Value::Integer(n) if n > 0 => Ok(Self::Count(n.min(i64::from(u32::MAX)) as u32)),
            other => Err(format!("{other}: expected a positive integer or \"auto\"")),
        }
    }
}

/// Reads `path` (if any), applies the `--set` overrides, and returns the spec, with every
/// unknown field, every value of a wrong type and every malformed override reported
/// together.
pub fn load(path: Option<&Path>, sets: &[String]) -> anyhow::Result<RunSpec> {
    let file_text = match path {
        Some(path) => std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
        None => String::new(),
    };
    let source = path.map_or("--set".to_string(), |p| p.display().to_string());
    let mut table = file_text.parse::<toml::Table>().with_context(|| format!("{source}: not valid TOML"))?;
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
    // The sections go to the RunSpec's messages, the rest to the spec file's own fields.
    let (sections, scalars): (toml::Table, toml::Table) = table.into_iter().partition(|(key, _)| is_section(key));
    let file: SpecFile = parse_reporting(scalars, &source, &mut problems)?.unwrap_or_default();
    let sections: RunSpec = parse_reporting(sections, &source, &mut problems)?.unwrap_or_default();
    if !problems.is_empty() {
        bail!("invalid run spec:\n  {}", problems.join("\n  "));
    }
    Ok(file.into_spec(sections))
}

/// `table` as a `T`, with every unknown field (serde_ignored) and every mistyped value
/// added to `problems` at once: a value the typed parse refuses is reported, taken out,
/// and the parse runs again.
fn parse_reporting<T: DeserializeOwned>(mut table: toml::Table, source: &str, problems: &mut Vec<String>) -> anyhow::Result<Option<T>> {
    let mut unknown = std::collections::BTreeSet::new();
    let mut parsed_value = None;
    for _ in 0..=64 {
        let text = toml::to_string(&table).context("the merged spec as TOML")?;
        let parsed = toml::de::Deserializer::parse(&text)
            .and_then(|deserializer| serde_ignored::deserialize(deserializer, |path| _ = unknown.insert(dotted(&path))));
        match parsed {
            Ok(parsed) => {
                parsed_value = Some(parsed);
                break;
            }
            Err(e) => {
                let Some(key) = e.span().and_then(|span| key_at(&text, span.start)) else {
                    problems.push(format!("{source}: {}", e.to_string().trim_end()));
                    break;
                };
                let value = remove_path(&mut table, &key).map_or_else(String::new, |v| v.to_string());
                problems.push(format!("{source}: {} = {value}: {}", key.join("."), e.message()));
            }
        }
    }
    for field in &unknown {
        problems.push(format!("{source}: unknown field `{field}`"));
    }
    Ok(parsed_value)
}

impl SpecFile {
    /// The spec: this file's fields over `sections`, the RunSpec of its section tables.
    fn into_spec(self, sections: RunSpec) -> RunSpec {
        let name = |n: Option<String>| n.unwrap_or_default();
        RunSpec {
            preset: name(self.preset),
            task: self.task.map(|t| t.to_string()).unwrap_or_default(),
            variant: self.variant.map(|v| v.to_string()).unwrap_or_default(),
            algo: self.algo.map(|a| a.to_string()).unwrap_or_default(),
            actors: match self.actors {
                None | Some(Actors::Auto) => 0,
                Some(Actors::Count(n)) => n,
            },
            envs_per_actor: self.envs_per_actor.map_or(0, NonZeroU32::get),
            epochs: self.epochs.map_or(0, NonZeroU32::get),
            steps_per_epoch: self.steps_per_epoch.map_or(0, NonZeroU64::get),
            segment_steps: self.segment_steps.map_or(0, NonZeroU32::get),
            seed: self.seed,
            run_dir: name(self.run_dir),
            run_id: name(self.run_id),
            skills: name(self.skills),
            learner_threads: match self.learner_threads {
                None | Some(Actors::Auto) => 0,
                Some(Actors::Count(n)) => n,
            },
            actor_patience_s: self.actor_patience_s.unwrap_or(0.0),
            keep_checkpoints: self.keep_checkpoints.unwrap_or(0),
            tensorboard_images: self.tensorboard_images.unwrap_or(0),
            max_actors: self.max_actors.unwrap_or(0),
            ..sections
        }
    }
}

/// A serde_ignored path as the dotted key a user writes (`dsr.k`).
fn dotted(path: &serde_ignored::Path<'_>) -> String {
    use serde_ignored::Path;
    match path {
        Path::Root => String::new(),
        Path::Map { parent, key } => match dotted(parent) {
            p if p.is_empty() => key.clone(),
            p => format!("{p}.{key}"),
        },
        Path::Seq { parent, index } => format!("{}[{index}]", dotted(parent)),
        Path::Some { parent } | Path::NewtypeStruct { parent } | Path::NewtypeVariant { parent } => dotted(parent),
    }
}

/// The dotted key of the `key = value` line of `text` (TOML as `toml::to_string` writes
/// it) that holds byte `offset`, with the `[section]` above it.
fn key_at(text: &str, offset: usize) -> Option<Vec<String>> {
    let before = text.get(..offset)?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = &text[line_start..];
    let key = line.split_once('=')?.0.trim().trim_matches('"').to_string();
    let section = before[..line_start].lines().rev().find_map(|l| l.trim().strip_prefix('[')?.strip_suffix(']').map(str::to_string));
    Some(section.into_iter().chain([key]).collect())
}

/// Takes the value at the dotted `path` out of `table`.
fn remove_path(table: &mut toml::Table, path: &[String]) -> Option<toml::Value> {
    match path {
        [] => None,
        [last] => table.remove(last),
        [first, rest @ ..] => remove_path(table.get_mut(first)?.as_table_mut()?, rest),
    }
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
    fn every_unknown_field_mistyped_value_and_bad_override_is_reported_together() {
        let sets = ["sede=2", "ppo.clpi=0.1", "epochs=-1", "task=3", "oops", "dsr.k=1", "zz=1"].map(String::from);
        let error = load(None, &sets).unwrap_err().to_string();
        for needle in ["`sede`", "`ppo.clpi`", "epochs = -1", "nonzero", "task = 3", "\"oops\"", "`dsr.k`", "`zz`"] {
            assert!(error.contains(needle), "{needle} missing from: {error}");
        }
        for (set, needles) in [
            ("task=3", &["task = 3", "string"][..]),
            ("algo=ppo2", &["ppo2", "ppo_bc"]),
            ("actors=0", &["actors = 0", "\"auto\""]),
            ("learner_threads=-2", &["learner_threads = -2", "\"auto\""]),
            ("ppo.width=32", &["unknown field `ppo.width`"]),
            ("dsr.rnd_rounds=-1", &["dsr.rnd_rounds = -1"]),
        ] {
            let error = load(None, &[set.into()]).unwrap_err().to_string();
            for needle in needles {
                assert!(error.contains(needle), "{set}: {needle} missing from: {error}");
            }
        }
    }

    /// The committed Snake Gather specs resolve, hold the HiPPO paper's settings, and the
    /// arms differ only in their switches.
    #[test]
    fn the_hippo_gather_specs_resolve_to_the_papers_settings() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/specs/hippo_gather");
        let resolve = |name: &str| {
            let spec = load(Some(&root.join(name)), &[]).unwrap();
            praxis_coordinator::spec::resolve(&spec, &std::env::temp_dir().join("praxis-spec-gather"))
                .unwrap_or_else(|e| panic!("{name}: {e}"))
        };
        let random = resolve("hippo_random_p.toml");
        let h = &random.hippo;
        assert_eq!((random.task.name(), random.steps_per_epoch, random.epochs), ("snake_gather", 100_000, 200));
        assert_eq!((h.latents, h.min_period, h.max_period, h.update_epochs, h.minibatches), (6, 5, 15, 10, 1));
        assert_eq!((h.learning_rate, h.clip, h.gamma, h.gae_lambda), (0.003, 0.1, 0.999, 1.0));
        assert_eq!((h.manager_hidden, h.skill_hidden, h.baseline_hidden), (32, 64, 32));
        assert!(h.random_period && h.bottleneck && h.skill_baseline);
        assert_eq!(random.task_info().max_episode_steps, 8000, "HiPPO's Snake horizon");
        let fixed = resolve("hippo_fixed_p.toml");
        assert_eq!(fixed.hippo, praxis_proto::config::HippoConfig { random_period: false, period: 10, ..h.clone() });
        let plain = resolve("hippo_no_skill_baseline.toml");
        assert_eq!(plain.hippo, praxis_proto::config::HippoConfig { skill_baseline: false, ..h.clone() });
        // Flat PPO in the same settings, and with action repeat over the same simulator steps.
        let ppo = resolve("ppo.toml");
        let p = &ppo.ppo;
        assert_eq!((p.learning_rate, p.clip, p.gamma, p.gae_lambda, p.update_epochs, p.minibatches), (0.003, 0.1, 0.999, 1.0, 10, 1));
        assert_eq!((p.entropy_coef, ppo.steps_per_epoch, ppo.epochs), (0.0, 100_000, 200));
        assert_eq!(ppo.flat_widths(), ([256, 64], 32), "the paper's (256, 64) policy and 2×32 value function");
        let repeat = resolve("ppo_action_repeat.toml");
        assert_eq!((repeat.ppo.clone(), repeat.env.repeat()), (ppo.ppo.clone(), 10));
        assert_eq!(repeat.steps_per_epoch * u64::from(repeat.env.repeat()), ppo.steps_per_epoch);
    }
}
