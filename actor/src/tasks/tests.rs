//! Tests of the manipulation envs: determinism, parameters, observations, the wire table.

use super::*;

#[test]
fn a_gif_frame_lasts_one_control_period_in_hundredths() {
    let mut params = Params::of(scene(Task::SlipperyPush).unwrap(), Variant::Source);
    assert_eq!(params.gif_delay_cs(), 4, "0.04 s per step");
    params.step_s = 0.025;
    assert_eq!(params.gif_delay_cs(), 3, "40 Hz rounds to 3 cs");
    params.step_s = 0.001;
    assert_eq!(params.gif_delay_cs(), 1, "never 0 (a GIF viewer's 'as fast as possible')");
}

fn trace(task: Task, variant: Variant, seed: u64) -> Vec<u32> {
    let mut env = ManipulationEnv::new(task, variant, seed).unwrap();
    let mut obs = vec![0.0; task.info().obs_dim];
    let mut actions = Rng::new(seed + 100);
    let mut bits = Vec::new();
    env.reset(&mut obs);
    for _ in 0..60 {
        let action: Vec<f32> = (0..4).map(|_| actions.range(-1.0, 1.0) as f32).collect();
        let outcome = env.step(&action, &mut obs).unwrap();
        bits.extend(obs.iter().map(|v| v.to_bits()));
        bits.push(outcome.reward.to_bits());
        if outcome.ended() {
            env.reset(&mut obs);
        }
    }
    bits
}

/// What `actor --resume` relies on: an episode replayed on a fresh env (any seed) from
/// the random state read before its reset, with the same actions, is the same env from
/// then on — observations, outcomes and the next episodes' resets, bit for bit.
#[test]
fn an_episode_replayed_from_its_reset_state_on_a_fresh_env_goes_on_bit_identically() {
    let bits = |obs: &[f32]| obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let draw = |rng: &mut Rng, dim: usize| (0..dim).map(|_| rng.range(-1.0, 1.0) as f32).collect::<Vec<f32>>();
    for &task in Task::ALL {
        for &variant in task.variants() {
            let mut info = task.info();
            // Gather's episodes are 8000 steps: three of 60 test the same.
            let short = EnvConfig { max_steps: Some(60), ..Default::default() };
            let config = if info.max_episode_steps > 1000 { short } else { EnvConfig::default() };
            info.max_episode_steps = config.max_steps.unwrap_or(info.max_episode_steps);
            let mut env = make_env_with(task, variant, &config, 11).unwrap();
            let mut obs = vec![0.0; info.obs_dim];
            let mut actions = Rng::new(3);
            let mut reset_state = env.random_state();
            env.reset(&mut obs);
            let mut since_reset = Vec::new();
            let mut resets = 0;
            // Into the third episode or later: the env has a history the replay lacks.
            for _ in 0..20 * info.max_episode_steps {
                if resets >= 2 && since_reset.len() >= 5 * info.act_dim {
                    break;
                }
                let action = draw(&mut actions, info.act_dim);
                let outcome = env.step(&action, &mut obs).unwrap();
                since_reset.extend_from_slice(&action);
                if outcome.ended() {
                    reset_state = env.random_state();
                    since_reset.clear();
                    env.reset(&mut obs);
                    resets += 1;
                }
            }
            let what = format!("{} {}", info.name, variant.name());
            assert!(resets >= 2 && !since_reset.is_empty(), "{what}: {resets} resets, {} actions", since_reset.len());
            let mut replayed = make_env_with(task, variant, &config, 999).unwrap();
            let mut replayed_obs = vec![0.0; info.obs_dim];
            replayed.set_random_state(reset_state);
            replayed.reset(&mut replayed_obs);
            for action in since_reset.chunks_exact(info.act_dim) {
                replayed.step(action, &mut replayed_obs).unwrap();
            }
            assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: the replay arrives at the observation");
            for t in 0..info.max_episode_steps as usize + 5 {
                let action = draw(&mut actions, info.act_dim);
                let outcome = env.step(&action, &mut obs).unwrap();
                assert_eq!(replayed.step(&action, &mut replayed_obs).unwrap(), outcome, "{what}: step {t} after the replay");
                assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: step {t} after the replay");
                if outcome.ended() {
                    env.reset(&mut obs);
                    replayed.reset(&mut replayed_obs);
                    assert_eq!(bits(&replayed_obs), bits(&obs), "{what}: the next episode's reset");
                }
            }
        }
    }
}

#[test]
fn same_seed_and_actions_give_bit_identical_observations_and_rewards() {
    for kind in manipulation_tasks() {
        for variant in [Variant::Source, Variant::Downstream] {
            assert_eq!(trace(kind, variant, 5), trace(kind, variant, 5), "{} {}", kind.name(), variant.name());
            assert_ne!(trace(kind, variant, 5), trace(kind, variant, 6), "{} {}: seeds should matter", kind.name(), variant.name());
        }
    }
}

#[test]
fn a_released_cube_falls_and_comes_to_rest_on_the_table() {
    let mut world = table_world(0.04, 4, TABLE_HALF, 1.0);
    let cube = dynamic_box(&mut world, Vector::new(0.0, 0.0, 0.2), CUBE_HALF, 1.0, CUBE_DENSITY);
    for _ in 0..200 {
        world.step();
    }
    let body = &world.bodies[cube];
    assert!((body.translation().z - CUBE_HALF).abs() < 0.002, "{:?}", body.translation());
    assert!(body.linvel().length() < 1e-3);
}

#[test]
fn a_closed_gripper_lifts_the_cube_on_source_table_cleanup() {
    let mut env = ManipulationEnv::new(Task::TableCleanup, Variant::Source, 2).unwrap();
    let mut obs = vec![0.0; 25];
    env.reset(&mut obs);
    let cube = env.state().object;
    env.gripper.teleport(&mut env.world, cube, MAX_OPENING);
    for _ in 0..4 {
        env.step(&[0.0, 0.0, 0.0, -1.0], &mut obs).unwrap();
    }
    assert!(env.state().held, "closing on the cube should grasp it");
    for _ in 0..4 {
        env.step(&[0.0, 0.0, 1.0, -1.0], &mut obs).unwrap();
    }
    let lifted = env.state();
    assert!(lifted.object.z > CUBE_HALF + 0.09, "the cube should rise with the gripper: {:?}", lifted.object);
    env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
    for _ in 0..20 {
        env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
    }
    assert!(!env.state().held && env.state().object.z < CUBE_HALF + 0.005, "opening releases the cube and it falls back");
}

/// How far a cube slides after a push of the given variant.
fn slide_after_push(variant: Variant) -> f32 {
    slide_after_push_with(variant, &EnvConfig::default())
}

fn slide_after_push_with(variant: Variant, overrides: &EnvConfig) -> f32 {
    let mut env = ManipulationEnv::with_env(Task::SlipperyPush, variant, overrides, 4).unwrap();
    let mut obs = vec![0.0; 25];
    env.reset(&mut obs);
    let cube = env.state().object;
    env.gripper.teleport(&mut env.world, cube - Vector::new(0.05, 0.0, 0.0), 0.0);
    for _ in 0..3 {
        env.step(&[0.8, 0.0, 0.0, -1.0], &mut obs).unwrap();
    }
    env.step(&[0.0, 0.0, 1.0, -1.0], &mut obs).unwrap();
    for _ in 0..30 {
        env.step(&[0.0, 0.0, 0.0, -1.0], &mut obs).unwrap();
    }
    env.state().object.x - cube.x
}

#[test]
fn a_pushed_cube_slides_farther_on_the_slippery_table() {
    let source = slide_after_push(Variant::Source);
    let downstream = slide_after_push(Variant::Downstream);
    assert!(source > 0.02, "the push should move the cube: {source}");
    assert!(downstream > source + 0.02, "low friction should let it slide farther: {downstream} vs {source}");
}

/// `[env]` changes the simulated physics: the source table with the downstream
/// friction slides the cube as far as the downstream variant does (the fingers are
/// locked there, closed here: the push is the same), and more friction than the
/// source's slides it less.
#[test]
fn a_friction_override_changes_how_far_a_pushed_cube_slides() {
    let source = slide_after_push(Variant::Source);
    let slippery = EnvConfig { table_friction: Some(0.25), object_friction: Some(0.25), ..Default::default() };
    let overridden = slide_after_push_with(Variant::Source, &slippery);
    assert!(overridden > source + 0.02, "friction 0.25 should let it slide farther: {overridden} vs {source}");
    let downstream = slide_after_push(Variant::Downstream);
    assert!((overridden - downstream).abs() < 0.01, "as far as downstream: {overridden} vs {downstream}");
    let sticky = EnvConfig { table_friction: Some(2.0), object_friction: Some(2.0), ..Default::default() };
    assert!(slide_after_push_with(Variant::Source, &sticky) < source, "more friction, less slide");
    // A bigger cube rests higher, and is what the observation's goal height follows.
    let big = EnvConfig { object_half: Some(0.04), ..Default::default() };
    let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &big, 4).unwrap();
    let mut obs = vec![0.0; 25];
    env.reset(&mut obs);
    for _ in 0..10 {
        env.step(&[0.0, 0.0, 0.0, 1.0], &mut obs).unwrap();
    }
    assert!((env.state().object.z - 0.04).abs() < 0.003 && (env.state().goal.z - 0.04).abs() < 1e-6, "{:?}", env.state());
    // A lower ceiling stops the gripper lower.
    let low = EnvConfig { ceiling: Some(0.15), ..Default::default() };
    let mut env = ManipulationEnv::with_env(Task::PyramidStack, Variant::Downstream, &low, 1).unwrap();
    env.reset(&mut obs);
    for _ in 0..20 {
        env.step(&[0.0, 0.0, 1.0, 1.0], &mut obs).unwrap();
    }
    assert!((env.state().gripper.z - 0.15).abs() < 0.01, "{:?}", env.state().gripper);
    // The parameters the env runs are the overridden ones.
    let env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &EnvConfig { max_steps: Some(7), ..slippery }, 1).unwrap();
    assert_eq!((env.params.table_friction, env.params.max_steps, env.params.fingers_locked), (0.25, 7, false));
}

/// `[env.randomize]`: every episode draws its own parameters from the env's stream, so
/// the same seed gives the same episodes and another seed others; observation noise
/// is drawn the same way.
#[test]
fn randomised_episodes_are_reproducible_per_seed() {
    let overrides = EnvConfig {
        obs_noise: Some(0.01),
        randomize: EnvRandomize { table_friction: Some([0.2, 1.0]), object_density: Some([500.0, 2000.0]), ..Default::default() },
        ..Default::default()
    };
    let episodes = |seed: u64| {
        let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &overrides, seed).unwrap();
        let mut obs = vec![0.0; 25];
        let mut out = Vec::new();
        for _ in 0..4 {
            env.reset(&mut obs);
            env.step(&[0.3, 0.0, 0.0, -1.0], &mut obs).unwrap();
            out.push((env.params.table_friction.to_bits(), env.params.object_density.to_bits(), obs[0].to_bits()));
        }
        out
    };
    let (a, b, other) = (episodes(5), episodes(5), episodes(6));
    assert_eq!(a, b, "the same seed, the same episodes");
    assert_ne!(a, other, "another seed, other episodes");
    let frictions: Vec<f32> = a.iter().map(|e| f32::from_bits(e.0)).collect();
    assert!(frictions.iter().all(|f| (0.2..=1.0).contains(f)), "{frictions:?}");
    assert!(frictions.windows(2).any(|w| w[0] != w[1]), "drawn per episode: {frictions:?}");
    // Noise: the observation differs from the noiseless one the env reports.
    let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, &overrides, 5).unwrap();
    let (mut noisy, mut clean) = (vec![0.0; 25], vec![0.0; 25]);
    env.reset(&mut noisy);
    env.observe(&mut clean);
    let spread = noisy.iter().zip(&clean).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(spread > 0.0 && spread < 0.06, "noise of σ 0.01: max deviation {spread}");
    // Without ranges or noise nothing extra is drawn: the default env is unchanged.
    let plain = |overrides: &EnvConfig| {
        let mut env = ManipulationEnv::with_env(Task::SlipperyPush, Variant::Source, overrides, 9).unwrap();
        let mut obs = vec![0.0; 25];
        env.reset(&mut obs);
        obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    };
    assert_eq!(plain(&EnvConfig::default()), plain(&EnvConfig { table_friction: Some(1.0), ..Default::default() }));
}

#[test]
fn a_gripper_passing_over_a_cube_leaves_it_alone() {
    // Regression: with rapier's contact recycling, stale finger–cube contacts from a
    // push dragged and lifted the cube while the fingers passed 3.5 cm above it.
    let mut env = ManipulationEnv::new(Task::SlipperyPush, Variant::Source, 1).unwrap();
    let mut obs = vec![0.0; 25];
    env.reset(&mut obs);
    let cube = env.state().object;
    env.gripper.teleport(&mut env.world, cube + Vector::new(0.0, 0.04, 0.0), 0.0);
    let plan = [[0.0, -0.4, 0.0], [0.0, -0.4, 0.0], [0.0, -0.4, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.6], [0.0, 0.0, 0.0]];
    for a in plan {
        env.step(&[a[0], a[1], a[2], -1.0], &mut obs).unwrap();
    }
    let before = env.state().object;
    for _ in 0..4 {
        env.step(&[0.3, -0.6, 0.0, -1.0], &mut obs).unwrap();
    }
    assert!(env.state().object.distance(before) < 1e-3, "{:?} → {:?}", before, env.state().object);
}

#[test]
fn invalid_actions_are_rejected_before_the_physics() {
    let mut env = ManipulationEnv::new(Task::PyramidStack, Variant::Source, 1).unwrap();
    let mut obs = vec![0.0; 25];
    env.reset(&mut obs);
    let before = env.state();
    assert!(matches!(env.step(&[0.0, f32::INFINITY, 0.0, 0.0], &mut obs), Err(ActionError::NonFinite { index: 1, .. })));
    assert!(matches!(env.step(&[0.0; 5], &mut obs), Err(ActionError::Length { got: 5, expected: 4 })));
    assert_eq!(env.state(), before);
}

#[test]
fn observations_follow_the_documented_layout() {
    let mut env = ManipulationEnv::new(Task::ComplexHook, Variant::Source, 3).unwrap();
    let mut obs = vec![f32::NAN; 43];
    env.reset(&mut obs);
    env.step(&[0.5, 0.0, 0.0, 1.0], &mut obs).unwrap();
    let s = env.state();
    assert!(obs.iter().all(|v| v.is_finite()));
    assert_eq!(&obs[0..3], &s.gripper.to_array());
    assert_eq!(&obs[10..13], &s.object.to_array());
    assert_eq!(&obs[13..16], &(s.object - s.gripper).to_array());
    assert_eq!(&obs[19..22], &s.goal.to_array());
    assert_eq!(&obs[22..25], &[0.0; 3]);
    assert_eq!(&obs[25..28], &s.hook.to_array());
    assert!((obs[5] - 0.5 * env.params.action_scale()).abs() < 1e-5, "gripper velocity·dt is the step's displacement");
}

#[test]
fn every_task_with_demonstrations_has_one_scene_and_a_controller_and_reach_has_none() {
    for &task in Task::ALL {
        let scenes = SCENES.iter().filter(|s| s.task == task).count();
        assert!(scenes <= 1, "{task}: {scenes} scene files");
        if task.info().dataset.is_some() {
            assert_eq!(scenes, 1, "{task} has demonstrations, so a scene");
            crate::scripted::Scripted::new(task, 1).unwrap();
        }
    }
    assert!(!is_manipulation(Task::Reach));
    let err = ManipulationEnv::new(Task::Reach, Variant::Source, 1).err().unwrap();
    assert_eq!(err, "task reach has no scene: it is not a manipulation task");
    assert_eq!(crate::scripted::Scripted::new(Task::Reach, 1).err().unwrap(), "task reach has no scripted controller");
    assert_eq!(manipulation_tasks(), [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack, Task::ComplexHook]);
}

#[test]
fn the_wire_task_table_matches_the_simulated_tasks() {
    for &task in Task::ALL {
        let info = task.info();
        for &variant in task.variants() {
            let mut env = make_env(task, variant, 1).unwrap();
            assert_eq!((env.obs_dim(), env.act_dim()), (info.obs_dim, info.act_dim), "{task} {variant}");
            // The scene writes every observation entry of the table's width.
            let mut obs = vec![f32::NAN; info.obs_dim];
            env.reset(&mut obs);
            assert!(obs.iter().all(|v| v.is_finite()), "{task} {variant}: {obs:?}");
            if let Some(scene) = scene(task) {
                assert_eq!(scene.task, task);
                assert_eq!(info.max_episode_steps, Params::of(scene, variant).max_steps, "{task} {variant}");
            }
        }
    }
}

#[test]
fn an_action_repeated_k_times_is_k_steps_of_the_plain_env() {
    let bits = |obs: &[f32]| obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    for task in [Task::SlipperyPush, Task::SnakeGather] {
        let repeated = EnvConfig { action_repeat: Some(3), ..Default::default() };
        repeated.check(task).unwrap();
        let (mut wrapped, mut plain) =
            (make_env_with(task, Variant::Source, &repeated, 4).unwrap(), make_env(task, Variant::Source, 4).unwrap());
        let od = task.info().obs_dim;
        let (mut a, mut b) = (vec![0.0; od], vec![0.0; od]);
        wrapped.reset(&mut a);
        plain.reset(&mut b);
        let mut actions = Rng::new(8);
        for _ in 0..5 {
            let action: Vec<f32> = (0..4).map(|_| actions.range(-1.0, 1.0) as f32).collect();
            let outcome = wrapped.step(&action, &mut a).unwrap();
            let mut reward = 0.0;
            for _ in 0..3 {
                reward += plain.step(&action, &mut b).unwrap().reward;
            }
            assert_eq!((bits(&a), outcome.reward), (bits(&b), reward), "{task}");
        }
    }
    let text = EnvConfig { action_repeat: Some(0), ..Default::default() }.check(Task::Reach).unwrap_err().to_string();
    assert!(text.contains("env.action_repeat = 0"), "{text}");
    // Gather's per-step reward range grows with the repeat; a success task's does not.
    let repeated = EnvConfig { action_repeat: Some(10), ..Default::default() };
    assert_eq!(repeated.reward_range(Task::SnakeGather), (-100.0, 80.0));
    assert_eq!(repeated.reward_range(Task::SlipperyPush), (0.0, 1.0));
}

/// A parameter that differs: its name, and its value in each set.
type Change = (&'static str, String, String);

/// The fields in which two parameter sets differ.
fn changed(a: &Params, b: &Params) -> Vec<Change> {
    let fields: [Change; 12] = [
        ("step_s", a.step_s.to_string(), b.step_s.to_string()),
        ("substeps", a.substeps.to_string(), b.substeps.to_string()),
        ("max_speed", a.max_speed.to_string(), b.max_speed.to_string()),
        ("workspace_min", format!("{:?}", a.workspace_min), format!("{:?}", b.workspace_min)),
        ("workspace_max", format!("{:?}", a.workspace_max), format!("{:?}", b.workspace_max)),
        ("max_steps", a.max_steps.to_string(), b.max_steps.to_string()),
        ("table_friction", a.table_friction.to_string(), b.table_friction.to_string()),
        ("object_friction", a.object_friction.to_string(), b.object_friction.to_string()),
        ("object_density", a.object_density.to_string(), b.object_density.to_string()),
        ("object_half", a.object_half.to_string(), b.object_half.to_string()),
        ("fingers_locked", a.fingers_locked.to_string(), b.fingers_locked.to_string()),
        ("obs_noise", a.obs_noise.to_string(), b.obs_noise.to_string()),
    ];
    // Every field is listed: the struct literal fails to build when one is added.
    let Params {
        step_s: _,
        substeps: _,
        max_speed: _,
        workspace_min: _,
        workspace_max: _,
        max_steps: _,
        table_friction: _,
        object_friction: _,
        object_density: _,
        object_half: _,
        fingers_locked: _,
        obs_noise: _,
    } = a;
    fields.into_iter().filter(|(_, x, y)| x != y).collect()
}

/// Fixed bodies of a scene besides the table: a tray's walls, the hook task's obstacles.
fn fixtures(task: Task, variant: Variant, seed: u64) -> usize {
    let env = ManipulationEnv::new(task, variant, seed).unwrap();
    let roles = env.roles();
    env.world().bodies.iter().filter(|(handle, body)| body.is_fixed() && roles(*handle) == Role::Fixture).count()
}

#[test]
fn each_papers_variant_changes_exactly_what_the_dsr_paper_changes() {
    let own = |v: f32| v.to_string();
    let expected: [(Task, Vec<Change>); 4] = [
        // Lower friction, and ReSkill's locked gripper.
        (
            Task::SlipperyPush,
            vec![
                ("table_friction", own(1.0), own(0.25)),
                ("object_friction", own(1.0), own(0.25)),
                ("fingers_locked", "false".into(), "true".into()),
            ],
        ),
        // The tray is a fixture of the scene; no parameter changes.
        (Task::TableCleanup, vec![]),
        // The gripper reaches higher, and nothing else.
        (
            Task::PyramidStack,
            vec![("workspace_max", format!("{:?}", Vector::new(0.25, 0.25, 0.30)), format!("{:?}", Vector::new(0.25, 0.25, 0.45)))],
        ),
        // Unseen objects and obstacles are the scene's; no parameter changes.
        (Task::ComplexHook, vec![]),
    ];
    for (task, fields) in expected {
        let source = Params::of_task(task, Variant::Source).unwrap();
        let paper = Params::of_task(task, Variant::Paper).unwrap();
        assert_eq!(changed(&source, &paper), fields, "{task}");
    }
    // The scene's changes: four tray walls, three obstacles and an unseen object.
    for seed in 0..5 {
        assert_eq!((fixtures(Task::TableCleanup, Variant::Source, seed), fixtures(Task::TableCleanup, Variant::Paper, seed)), (0, 4));
        assert_eq!((fixtures(Task::ComplexHook, Variant::Source, seed), fixtures(Task::ComplexHook, Variant::Paper, seed)), (0, 3));
        assert_eq!(fixtures(Task::PyramidStack, Variant::Paper, seed), 0);
        assert_eq!(fixtures(Task::SlipperyPush, Variant::Paper, seed), 0);
    }
    let shape = |variant| ManipulationEnv::new(Task::ComplexHook, variant, 3).unwrap().object_shape;
    assert_ne!(shape(Variant::Paper), super::complex_hook::ObjectShape::Cube);
    assert_eq!(shape(Variant::Source), super::complex_hook::ObjectShape::Cube);
    // Praxis's own shift differs from the paper's only in pyramid_stack's 40 Hz control.
    for task in manipulation_tasks() {
        let paper = Params::of_task(task, Variant::Paper).unwrap();
        let downstream = Params::of_task(task, Variant::Downstream).unwrap();
        let extra: Vec<&str> = changed(&paper, &downstream).into_iter().map(|(name, ..)| name).collect();
        assert_eq!(extra, if task == Task::PyramidStack { vec!["step_s"] } else { vec![] }, "{task}");
    }
}
