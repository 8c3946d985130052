//! Resolving a gRPC `RunSpec` into a validated [`RunConfig`].

use std::path::{Path, PathBuf};

use praxis_proto::config::{Algo, ConfigErrors, EnvConfig, FieldError, RunConfig, Variant, defaults};
use praxis_proto::grpc::{EnvOverrides, EnvRandomize, RunSpec};
use praxis_proto::registry::MAIN_JOB;
use praxis_proto::skills::{SkillsFile, SkillsMeta};

/// Cores this process may use: the default actor count ("auto").
pub fn available_cores() -> u32 {
    std::thread::available_parallelism().map_or(1, |n| n.get() as u32)
}

/// Applies the built-in defaults to every field left at 0 / "" and validates the result,
/// including the skills file of a skill-based algo (readable, intact, made for the task's
/// observations, and a horizon equal to `segment_steps`). Every invalid field is named,
/// with its value, in the error. The skills file is read where the spec names it: for
/// tools of the user's own; a server confines it with [`resolve_served`].
pub fn resolve(spec: &RunSpec, runs_root: &Path) -> Result<RunConfig, ConfigErrors> {
    resolve_with(spec, runs_root, None)
}

/// [`resolve`] for a spec a client sent: its skills file must lie inside `skills_root`
/// (a path relative to it, or an absolute one that resolves inside it).
pub fn resolve_served(spec: &RunSpec, runs_root: &Path, skills_root: &Path) -> Result<RunConfig, ConfigErrors> {
    resolve_with(spec, runs_root, Some(skills_root))
}

fn resolve_with(spec: &RunSpec, runs_root: &Path, skills_root: Option<&Path>) -> Result<RunConfig, ConfigErrors> {
    let mut name_errors = Vec::new();
    let mut config = settings(spec, runs_root, &mut name_errors);
    let mut skill_errors = config.unread_overrides(spec);
    let skills_meta = read_skills(spec, &mut config, skills_root, &mut skill_errors);
    if spec.segment_steps == 0 {
        config.segment_steps = config.default_segment_steps(skills_meta.as_ref());
    }
    if let Some(meta) = &skills_meta {
        skill_errors.extend(config.check_skills(meta, &spec.skills));
    }
    let mut errors = name_errors;
    let checked = config.validate().err().map(|e| e.0).unwrap_or_default();
    if errors.is_empty() {
        errors.extend(checked);
        errors.extend(skill_errors);
    } else {
        // With a name unknown, the checks that combine names would judge a default in its
        // place: only the fields that stand alone are reported with it.
        errors.extend(checked.into_iter().filter(|e| !COMBINED.contains(&e.field.as_str())));
    }
    if errors.is_empty() { Ok(config) } else { Err(ConfigErrors(errors)) }
}

/// The run `spec` names, before its skills file is read: its names (a preset's where it
/// leaves them empty), every plain field with the built-in default of a 0, and its
/// sections with the defaults its algorithm declares for the run, then the spec's
/// overrides. An unknown name or a folder outside the runs root is an error in `errors`.
pub fn settings(spec: &RunSpec, runs_root: &Path, errors: &mut Vec<FieldError>) -> RunConfig {
    // The names first: a field that names nothing known is answered with the known names.
    let preset: Option<praxis_proto::registry::Preset> = parse_name("preset", &spec.preset, errors);
    let task = parse_name("task", &spec.task, errors).or(preset.map(|p| p.task));
    let algo = parse_name("algo", &spec.algo, errors).or(preset.map(|p| p.algo));
    let variant = parse_name("variant", &spec.variant, errors).or(preset.map(|p| p.variant));
    // A name left empty defaults by the others: a task's algo is the main job's where it
    // has demonstrations, an algo that needs skills runs on the main job's task, and a
    // hierarchical algo on the paper's shifted variant where the task has one.
    let (task, algo) = match (task, algo) {
        (Some(task), algo) => (task, algo.unwrap_or_else(|| Algo::default_for(task))),
        (None, Some(algo)) if needs_skills_of(algo, spec) => (MAIN_JOB.task, algo),
        (None, algo) => (defaults::TASK, algo.unwrap_or(defaults::ALGO)),
    };
    let variant = variant.unwrap_or(if algo.is_hierarchical() && task.variants().contains(&Variant::Paper) {
        Variant::Paper
    } else {
        defaults::VARIANT
    });
    let run_id = if spec.run_id.is_empty() { generate_run_id(task.name()) } else { spec.run_id.clone() };
    let nonzero = |value: u32, default: u32| if value == 0 { default } else { value };
    let run_dir = if spec.run_dir.is_empty() {
        runs_root.join(&run_id)
    } else {
        run_folder(runs_root, &spec.run_dir).unwrap_or_else(|reason| {
            errors.push(FieldError { field: "run_dir".into(), value: format!("{:?}", spec.run_dir), reason });
            runs_root.join(&run_id)
        })
    };
    let mut env_errors = Vec::new();
    let mut config = RunConfig {
        task,
        variant,
        algo,
        actors: nonzero(spec.actors, available_cores()),
        envs_per_actor: nonzero(spec.envs_per_actor, defaults::ENVS_PER_ACTOR),
        epochs: nonzero(spec.epochs, preset.map_or(defaults::EPOCHS, |p| p.epochs)),
        steps_per_epoch: if spec.steps_per_epoch == 0 { defaults::STEPS_PER_EPOCH } else { spec.steps_per_epoch },
        seed: spec.seed.unwrap_or(defaults::SEED),
        segment_steps: spec.segment_steps,
        run_dir,
        env: apply_env_overrides(spec.env.as_ref(), &mut env_errors),
        run_id,
        learner_threads: nonzero(spec.learner_threads, available_cores()),
        actor_patience_s: spec.actor_patience_s,
        keep_checkpoints: nonzero(spec.keep_checkpoints, defaults::KEEP_CHECKPOINTS),
        tensorboard_images: spec.tensorboard_images,
        ..RunConfig::default()
    };
    errors.extend(env_errors);
    // The sections whose defaults depend on the run, then every section's overrides.
    config.set_run_defaults(spec);
    config.apply_sections(spec, errors);
    // Room for ScaleActors and actor hosts: as asked (validated later), else twice the
    // cores, at least 4, at most 256.
    config.max_actors = if spec.max_actors > 0 { spec.max_actors } else { (2 * available_cores()).clamp(4, 256).max(config.actors) };
    config
}

/// Whether the run `spec` names needs a skills file (with the defaults its fields left at
/// 0 resolve to), as [`resolve`] decides it.
pub fn needs_skills(spec: &RunSpec) -> bool {
    settings(spec, Path::new("runs"), &mut Vec::new()).needs_skills()
}

/// Reads the skills file `spec` names where the run needs one (confined to `skills_root`
/// when given) into `config.skills`, and returns its meta; a file that cannot be read, or
/// one named for a run that takes none, is an error in `errors`.
fn read_skills(spec: &RunSpec, config: &mut RunConfig, skills_root: Option<&Path>, errors: &mut Vec<FieldError>) -> Option<SkillsMeta> {
    let field = |reason: String| FieldError { field: "skills".into(), value: format!("{:?}", spec.skills), reason };
    if !config.needs_skills() {
        if !spec.skills.is_empty() {
            errors.push(field(format!("{} takes no skills file", config.describe())));
        }
        return None;
    }
    // A file that cannot be read keeps its name, for the checks that need one named.
    config.skills = PathBuf::from(&spec.skills);
    if spec.skills.is_empty() {
        return None;
    }
    let path = match skills_root {
        None => Ok(PathBuf::from(&spec.skills)),
        Some(root) => inside(root, &spec.skills).map_err(|e| format!("must be a file inside the skills root ({e})")),
    };
    match path.and_then(|path| SkillsFile::read(&path).map(|file| (path, file))) {
        Ok((path, file)) => {
            config.skills = path;
            Some(file.meta)
        }
        Err(e) => {
            errors.push(field(e));
            None
        }
    }
}

/// A run folder a client names: relative to the runs root, with plain names only (no
/// absolute path, no `..`), and no symlink on the way that leads out of the root.
pub fn run_folder(runs_root: &Path, value: &str) -> Result<PathBuf, String> {
    use std::path::Component;
    let relative = Path::new(value);
    if !relative.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err("must be a folder inside the runs root, relative to it (no absolute path, no ..)".into());
    }
    let dir = runs_root.join(relative);
    // The deepest part that exists already must resolve inside the root.
    if let Ok(root) = runs_root.canonicalize() {
        let existing = dir.ancestors().find(|a| a.exists()).unwrap_or(runs_root);
        if resolved_within(&root, existing)?.is_none() {
            return Err(format!("{} leads out of the runs root {}", existing.display(), root.display()));
        }
    }
    Ok(dir)
}

/// `value` — a name or a relative folder under `root`, or an absolute folder — as the
/// existing folder it names, which must lie inside `root` once every symlink is resolved
/// (so neither `..` nor a link leads out of it).
pub fn inside(root: &Path, value: &str) -> Result<PathBuf, String> {
    let path = Path::new(value);
    let candidate = if path.is_absolute() { path.to_path_buf() } else { root.join(path) };
    let root = root.canonicalize().map_err(|e| format!("{}: {e}", root.display()))?;
    resolved_within(&root, &candidate)?.ok_or_else(|| format!("not inside {}", root.display()))
}

/// `path` with every symlink resolved, if that lies inside the canonical `root`.
fn resolved_within(root: &Path, path: &Path) -> Result<Option<PathBuf>, String> {
    let resolved = path.canonicalize().map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(resolved.starts_with(root).then_some(resolved))
}

/// Fields whose checks combine the task, the variant and the algo.
const COMBINED: &[&str] = &["variant", "algo", "skills", "segment_steps"];

/// `value` as a `T` (`None` when empty); an unknown name is a field error listing the known ones.
fn parse_name<T: std::str::FromStr<Err = praxis_proto::config::UnknownName>>(
    field: &str,
    value: &str,
    errors: &mut Vec<FieldError>,
) -> Option<T> {
    if value.is_empty() {
        return None;
    }
    value
        .parse()
        .map_err(|e: praxis_proto::config::UnknownName| {
            errors.push(FieldError { field: field.into(), value: format!("{value:?}"), reason: format!("unknown; known: {}", e.known) })
        })
        .ok()
}

/// Whether a run of `algo` with `spec`'s sections needs a skills file.
fn needs_skills_of(algo: Algo, spec: &RunSpec) -> bool {
    let mut config = RunConfig { algo, ..RunConfig::default() };
    config.set_run_defaults(spec);
    config.apply_sections(spec, &mut Vec::new());
    config.needs_skills()
}

/// The resolved config as a spec again, for `RunStatus.spec`.
pub fn to_spec(config: &RunConfig) -> RunSpec {
    let mut spec = RunSpec {
        task: config.task.to_string(),
        variant: config.variant.to_string(),
        algo: config.algo.to_string(),
        actors: config.actors,
        envs_per_actor: config.envs_per_actor,
        epochs: config.epochs,
        steps_per_epoch: config.steps_per_epoch,
        seed: Some(config.seed),
        run_dir: config.run_dir.display().to_string(),
        run_id: config.run_id.clone(),
        segment_steps: config.segment_steps,
        learner_threads: config.learner_threads,
        actor_patience_s: config.actor_patience_s,
        keep_checkpoints: config.keep_checkpoints,
        tensorboard_images: config.tensorboard_images,
        max_actors: config.max_actors,
        skills: config.skills.display().to_string(),
        env: (!config.env.is_default()).then(|| env_overrides(&config.env)),
        ..Default::default()
    };
    config.write_sections(&mut spec);
    // Only what its algo reads: the resolved spec resolves again.
    praxis_proto::config::retain_overrides(&mut spec, |section, field| config.algo.reads(section, field));
    spec
}

/// `[env]` as the gRPC message.
fn env_overrides(env: &EnvConfig) -> EnvOverrides {
    let range = |r: Option<[f64; 2]>| r.map_or_else(Vec::new, |r| r.to_vec());
    let r = &env.randomize;
    EnvOverrides {
        table_friction: env.table_friction,
        object_friction: env.object_friction,
        object_density: env.object_density,
        object_half: env.object_half,
        ceiling: env.ceiling,
        step_s: env.step_s,
        substeps: env.substeps,
        max_steps: env.max_steps,
        max_speed: env.max_speed,
        fingers_locked: env.fingers_locked,
        obs_noise: env.obs_noise,
        mass_scale: env.mass_scale,
        inertia_scale: env.inertia_scale,
        joint_damping: env.joint_damping,
        floor_friction: env.floor_friction,
        scaled_bodies: env.scaled_bodies,
        damped_joints: env.damped_joints,
        apples: env.apples,
        bombs: env.bombs,
        activity_range: env.activity_range,
        action_repeat: env.action_repeat,
        randomize: (!r.is_empty()).then(|| EnvRandomize {
            table_friction: range(r.table_friction),
            object_friction: range(r.object_friction),
            object_density: range(r.object_density),
            object_half: range(r.object_half),
            max_speed: range(r.max_speed),
            obs_noise: range(r.obs_noise),
            mass_scale: range(r.mass_scale),
            inertia_scale: range(r.inertia_scale),
            joint_damping: range(r.joint_damping),
            floor_friction: range(r.floor_friction),
        }),
    }
}

/// The gRPC `[env]` as the config's, validated for `task` (for tools that simulate a task
/// outside a run: `praxis render --set env.x=…`).
pub fn env_config(overrides: Option<&EnvOverrides>, task: praxis_proto::config::Task) -> Result<EnvConfig, ConfigErrors> {
    let mut errors = Vec::new();
    let env = apply_env_overrides(overrides, &mut errors);
    if !errors.is_empty() {
        return Err(ConfigErrors(errors));
    }
    env.check(task)?;
    Ok(env)
}

/// The gRPC `[env]` as the config's; a range that is not empty or [low, high] is named.
fn apply_env_overrides(overrides: Option<&EnvOverrides>, errors: &mut Vec<FieldError>) -> EnvConfig {
    let Some(o) = overrides else { return EnvConfig::default() };
    let mut range = |name: &str, values: &[f64]| -> Option<[f64; 2]> {
        match values {
            [] => None,
            [low, high] => Some([*low, *high]),
            _ => {
                errors.push(FieldError {
                    field: format!("env.randomize.{name}"),
                    value: format!("{values:?}"),
                    reason: "must be empty or [low, high]".into(),
                });
                None
            }
        }
    };
    let randomize = o.randomize.clone().unwrap_or_default();
    EnvConfig {
        table_friction: o.table_friction,
        object_friction: o.object_friction,
        object_density: o.object_density,
        object_half: o.object_half,
        ceiling: o.ceiling,
        step_s: o.step_s,
        substeps: o.substeps,
        max_steps: o.max_steps,
        max_speed: o.max_speed,
        fingers_locked: o.fingers_locked,
        obs_noise: o.obs_noise,
        mass_scale: o.mass_scale,
        inertia_scale: o.inertia_scale,
        joint_damping: o.joint_damping,
        floor_friction: o.floor_friction,
        scaled_bodies: o.scaled_bodies,
        damped_joints: o.damped_joints,
        apples: o.apples,
        bombs: o.bombs,
        activity_range: o.activity_range,
        action_repeat: o.action_repeat,
        randomize: praxis_proto::config::EnvRandomize {
            table_friction: range("table_friction", &randomize.table_friction),
            object_friction: range("object_friction", &randomize.object_friction),
            object_density: range("object_density", &randomize.object_density),
            object_half: range("object_half", &randomize.object_half),
            max_speed: range("max_speed", &randomize.max_speed),
            obs_noise: range("obs_noise", &randomize.obs_noise),
            mass_scale: range("mass_scale", &randomize.mass_scale),
            inertia_scale: range("inertia_scale", &randomize.inertia_scale),
            joint_damping: range("joint_damping", &randomize.joint_damping),
            floor_friction: range("floor_friction", &randomize.floor_friction),
        },
    }
}

/// `<task>-<yyyymmdd>-<hhmmss>-<4 hex>`: sortable by time, unique by its random suffix.
pub fn generate_run_id(task: &str) -> String {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let secs = now.as_secs();
    let (year, month, day) = civil_from_days((secs / 86_400) as i64);
    let time = secs % 86_400;
    let mut random = [0u8; 2];
    if std::fs::File::open("/dev/urandom").and_then(|mut f| std::io::Read::read_exact(&mut f, &mut random)).is_err() {
        random = (now.subsec_nanos() as u16 ^ std::process::id() as u16).to_le_bytes();
    }
    let task: String = task.chars().filter(|c| c.is_ascii_lowercase() || c.is_ascii_digit()).take(16).collect();
    format!("{task}-{year:04}{month:02}{day:02}-{:02}{:02}{:02}-{:02x}{:02x}", time / 3600, time / 60 % 60, time % 60, random[0], random[1])
}

/// Days since 1970-01-01 to (year, month, day), Howard Hinnant's `civil_from_days`.
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;
    use praxis_proto::config::{HippoConfig, Task};
    use praxis_proto::grpc::{DsrOverrides, HippoOverrides, PpoOverrides};

    #[test]
    fn a_setting_the_algo_does_not_read_is_refused_naming_both() {
        let clip = Some(PpoOverrides { clip: Some(0.15), ..Default::default() });
        let errors = resolve(&RunSpec { algo: "hippo".into(), ppo: clip, ..Default::default() }, Path::new("runs")).unwrap_err();
        assert_eq!(errors.0.len(), 1, "{errors}");
        let text = errors.to_string();
        assert!(text.contains("ppo.clip = 0.15: algo hippo does not read it (it reads [hippo]"), "{text}");
        // Read where the algo reads it: hippo's own clip, every other algo's [ppo].
        let own = Some(HippoOverrides { clip: Some(0.15), ..Default::default() });
        assert_eq!(
            resolve(&RunSpec { algo: "hippo".into(), hippo: own, ..Default::default() }, Path::new("runs")).unwrap().hippo.clip,
            0.15
        );
        assert_eq!(resolve(&RunSpec { ppo: clip, ..Default::default() }, Path::new("runs")).unwrap().ppo.clip, 0.15);
        // Of the shared [dsr], only the fields of the algo's variant.
        let rnd = Some(DsrOverrides { rnd_k: Some(-100.0), ..Default::default() });
        let spec = RunSpec { task: "slippery_push".into(), algo: "reskill".into(), dsr: rnd, ..Default::default() };
        let fields: Vec<String> = resolve(&spec, Path::new("runs")).unwrap_err().0.into_iter().map(|e| e.field).collect();
        assert!(fields.contains(&"dsr.rnd_k".to_string()), "{fields:?}");
        // Of [ppo], the per-layer widths only where the policy is flat.
        let widths = Some(PpoOverrides { second_hidden: Some(32), ..Default::default() });
        let spec = RunSpec { task: "slippery_push".into(), algo: "dsr".into(), ppo: widths, ..Default::default() };
        let text = resolve(&spec, Path::new("runs")).unwrap_err().to_string();
        assert!(text.contains("ppo.second_hidden = 32: algo dsr does not read it"), "{text}");
        let flat = RunSpec { algo: "ppo".into(), ppo: widths, ..Default::default() };
        assert_eq!(resolve(&flat, Path::new("runs")).unwrap().flat_widths(), ([64, 32], 64));
    }

    #[test]
    fn names_left_empty_default_by_the_others_and_a_preset_fills_them() {
        let settings = |spec: RunSpec| {
            let mut errors = Vec::new();
            let config = settings(&spec, Path::new("runs"), &mut errors);
            assert!(errors.is_empty(), "{errors:?}");
            (config.task, config.variant, config.algo, config.epochs)
        };
        let main = (Task::SlipperyPush, Variant::Paper, Algo::Dsr, MAIN_JOB.epochs);
        assert_eq!(settings(RunSpec { preset: "main_job".into(), ..Default::default() }), main);
        assert_eq!(settings(RunSpec { algo: "dsr".into(), ..Default::default() }), (main.0, main.1, main.2, defaults::EPOCHS));
        assert_eq!(settings(RunSpec { task: "table_cleanup".into(), ..Default::default() }).2, Algo::Dsr);
        assert_eq!(settings(RunSpec { task: "table_cleanup".into(), algo: "ppo".into(), ..Default::default() }).1, Variant::Source);
        assert_eq!(settings(RunSpec::default()), (defaults::TASK, defaults::VARIANT, defaults::ALGO, defaults::EPOCHS));
        // HiPPO from scratch takes no skills, so no task of the main job's.
        assert_eq!(settings(RunSpec { algo: "hippo".into(), ..Default::default() }).0, defaults::TASK);
        let spec = RunSpec { preset: "main_job".into(), variant: "source".into(), epochs: 3, ..Default::default() };
        assert_eq!(settings(spec), (Task::SlipperyPush, Variant::Source, Algo::Dsr, 3));
        let errors = resolve(&RunSpec { preset: "nightly".into(), ..Default::default() }, Path::new("runs")).unwrap_err();
        assert!(errors.to_string().contains("preset = \"nightly\": unknown; known: main_job"), "{errors}");
    }

    #[test]
    fn civil_dates_by_hand() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_436), (2025, 12, 14));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn a_hippo_spec_resolves_segments_to_its_longest_period_and_the_mode_defaults() {
        let hippo = |overrides: HippoOverrides| RunSpec { algo: "hippo".into(), hippo: Some(overrides), ..Default::default() };
        let config = resolve(&hippo(HippoOverrides::default()), Path::new("runs")).unwrap();
        assert_eq!((config.segment_steps, config.hippo.latents, config.skills.as_os_str().is_empty()), (15, 6, true));
        assert_eq!(config.hippo.skill_init_log_std, 0.0);
        let fixed =
            resolve(&hippo(HippoOverrides { random_period: Some(false), period: Some(8), ..Default::default() }), Path::new("runs"));
        assert_eq!(fixed.unwrap().segment_steps, 8);
        // Adapting skills: its own σ default, and the skills file is required and read.
        let adapting = HippoOverrides { latents: Some(0), ..Default::default() };
        let spec = RunSpec { task: "slippery_push".into(), skills: "/nonexistent/s.bin".into(), ..hippo(adapting) };
        let errors = resolve(&spec, Path::new("runs")).unwrap_err();
        assert_eq!(errors.0.iter().map(|e| e.field.as_str()).collect::<Vec<_>>(), ["skills"], "{errors}");
        assert_eq!(HippoConfig::for_latents(0).skill_init_log_std, -3.0);
        // The resolved spec round-trips.
        let again = resolve(&to_spec(&config), Path::new("runs")).unwrap();
        assert_eq!(again.hippo, config.hippo);
    }

    #[test]
    fn an_empty_spec_resolves_to_the_defaults() {
        let config = resolve(&RunSpec::default(), Path::new("runs")).unwrap();
        assert_eq!(config.task, praxis_proto::config::Task::Reach);
        assert_eq!(config.actors, available_cores());
        assert_eq!(config.steps_per_epoch, defaults::STEPS_PER_EPOCH);
        assert!(config.run_id.starts_with("reach-"), "{}", config.run_id);
        assert_eq!(config.run_dir, Path::new("runs").join(&config.run_id));
        praxis_proto::ids::validate_run_id(&config.run_id).unwrap();
    }

    #[test]
    fn overrides_apply_and_bad_values_name_their_field() {
        let spec =
            RunSpec { ppo: Some(PpoOverrides { clip: Some(0.1), update_epochs: Some(0), ..Default::default() }), ..Default::default() };
        let errors = resolve(&spec, Path::new("runs")).unwrap_err();
        assert_eq!(errors.0.len(), 1);
        assert_eq!(errors.0[0].field, "ppo.update_epochs");
        let spec = RunSpec { ppo: Some(PpoOverrides { clip: Some(0.1), ..Default::default() }), ..Default::default() };
        let config = resolve(&spec, Path::new("runs")).unwrap();
        assert_eq!(config.ppo.clip, 0.1);
        // The resolved spec resolves to the same run, in the folder a runs root gives it.
        let again = resolve(&RunSpec { run_dir: String::new(), ..to_spec(&config) }, Path::new("elsewhere")).unwrap();
        assert_eq!(again.run_dir, Path::new("elsewhere").join(&config.run_id));
        assert_eq!(RunConfig { run_dir: config.run_dir.clone(), ..again }, config);
        // A folder a client names lies inside the root.
        for bad in ["/abs/run", "../up", "a/../../b", "./x"] {
            let errors = resolve(&RunSpec { run_dir: bad.into(), ..Default::default() }, Path::new("runs")).unwrap_err();
            assert_eq!(errors.0[0].field, "run_dir", "{bad}: {errors}");
        }
        assert_eq!(run_folder(Path::new("runs"), "a/b").unwrap(), Path::new("runs/a/b"));
    }

    #[test]
    fn unknown_names_are_answered_with_the_known_ones_beside_the_other_problems() {
        let spec = RunSpec {
            task: "fly".into(),
            algo: "ppo2".into(),
            variant: "downstream".into(),
            epochs: 2_000_000,
            dsr: Some(DsrOverrides { skill_objective: Some("episode".into()), ..Default::default() }),
            ..Default::default()
        };
        let errors = resolve(&spec, Path::new("runs")).unwrap_err();
        let fields: Vec<&str> = errors.0.iter().map(|e| e.field.as_str()).collect();
        // Not "variant": reach, put in fly's place, has no downstream variant, but fly was not reach.
        assert_eq!(fields, ["task", "algo", "dsr.skill_objective", "epochs"]);
        let text = errors.to_string();
        assert!(text.contains("task = \"fly\": unknown; known: reach, slippery_push"), "{text}");
        assert!(text.contains("algo = \"ppo2\": unknown; known: dsr,"), "{text}");
        assert!(text.contains("dsr.skill_objective = \"episode\": unknown; known: per_step, segment"), "{text}");
    }
}
