//! The ant: at rest, under a trot, falling, and under `[env]` changes.

use super::ant::{self, Ant, trot};
use super::*;
use crate::env::Env;
use praxis_proto::registry::Task;

fn physics() -> RobotPhysics {
    RobotPhysics::new(ant::STEP_S, ant::SUBSTEPS, ant::JOINT_DAMPING, ant::FRICTION)
}

/// The XML's initial pose without noise, at rest, written out.
fn init_qpos() -> [f32; 15] {
    let mut q = [0.0; 15];
    (q[2], q[3]) = (ant::INIT_Z, 1.0);
    (q[8], q[10], q[12], q[14]) = (1.0, -1.0, -1.0, 1.0);
    assert_eq!(q, ant::init_qpos());
    q
}

/// Torso displacement in the plane between two points.
fn planar_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// With zero action the ant sags onto its joint limits (its hinges hold nothing but
/// damping 1, so the sag is slow: about 40 s), then stands: no fall, no explosion, a creep
/// of a tenth of a millimetre a second.
#[test]
fn the_ant_at_rest_settles_and_stays_standing_for_10000_steps() {
    let mut ant = Ant::build(&physics(), &mut praxis_policy::rng::Rng::new(7));
    let start = ant.com_xy();
    let mut settled = start;
    for t in 0..10_000 {
        ant.step(&[0.0; ant::JOINTS]).unwrap();
        assert!(!ant.fallen(), "step {t}: the torso at {:?}", ant.torso_position());
        if t == 7_999 {
            settled = ant.com_xy();
        }
    }
    let (end, qvel) = (ant.com_xy(), ant.qvel());
    println!(
        "rest: sag {:.4} m, then {:.6} m, height {:.4}",
        planar_distance(start, settled),
        planar_distance(settled, end),
        ant.torso_position().z
    );
    // Measured (seed 7): 0.146 m of sag, then 2.0 mm over the last 2000 steps.
    assert!(planar_distance(start, settled) < 0.2, "the sag moves it {:.3} m", planar_distance(start, settled));
    assert!(planar_distance(settled, end) < 0.005, "then it creeps {:.4} m in 20 s", planar_distance(settled, end));
    assert!(qvel.iter().all(|v| v.abs() < 0.01), "at rest: {qvel:?}");
}

#[test]
fn a_trot_carries_the_ant_forward() {
    let mut ant = Ant::at(&physics(), &init_qpos(), &[0.0; 14]);
    let start = ant.com_xy();
    for t in 0..1_000 {
        ant.step(&trot(t)).unwrap();
        assert!(!ant.fallen(), "step {t}");
    }
    let end = ant.com_xy();
    let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
    println!("trot: {dx:.3} m forward, {dy:.3} m sideways in 10 s");
    assert!(dx > 3.0 && dy.abs() < 0.5 * dx, "10 s of trot: ({dx:.3}, {dy:.3}) m");
}

/// Upside down, the torso drops to the floor: the episode ends as a failure with rllab's
/// dying cost.
#[test]
fn a_flipped_ant_falls_and_its_episode_ends_with_the_dying_cost() {
    let mut env = gather::GatherEnv::<Ant>::new(physics(), gather::GatherParams::hippo(5_000), 3);
    let mut obs = vec![0.0f32; env.obs_dim()];
    env.reset(&mut obs);
    let mut flipped = init_qpos();
    (flipped[3], flipped[4]) = (0.0, 1.0);
    env.set_robot(Ant::at(&physics(), &flipped, &[0.0; 14]));
    env.set_objects(vec![gather::Object { x: 4.0, y: 4.0, apple: true }]);
    let mut steps = 0;
    let outcome = loop {
        steps += 1;
        let outcome = env.step(&[0.0; ant::JOINTS], &mut obs).unwrap();
        if outcome.end.is_some() || steps == 500 {
            break outcome;
        }
        assert_eq!((outcome.reward, outcome.end), (0.0, None), "step {steps}");
    };
    assert_eq!(outcome.end, Some(crate::env::EpisodeEnd::Failure), "after {steps} steps");
    assert_eq!(outcome.reward, praxis_proto::registry::GATHER_DYING_COST);
    assert!(env.robot().torso_position().z < ant::ALIVE_Z.0, "{steps} steps");
}

/// The same seed gives the same episode to the bit; another seed another.
#[test]
fn ant_gather_is_bit_identical_per_seed() {
    let run = |seed: u64| {
        let env = gather::GatherEnv::<Ant>::new(physics(), gather::GatherParams::hippo(5_000), seed);
        super::tests::episode_bits(env, |t| trot(t).to_vec())
    };
    assert_eq!(run(11), run(11));
    assert_ne!(run(11), run(12));
}

/// Proprioception is MuJoCo's qpos[2..] then qvel, 27 values; the heading is the torso's x
/// axis in the plane.
#[test]
fn the_ants_proprioception_and_heading_follow_mujocos_layout() {
    let yaw = 0.7f32;
    let mut qpos = init_qpos();
    (qpos[3], qpos[6]) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
    // Body-frame angular velocity and joint rates of their own, so a frame mix-up shows.
    let mut qvel = [0.0; 14];
    qvel[..6].copy_from_slice(&[0.3, -0.2, 0.1, 0.4, -0.1, 0.25]);
    for (j, rate) in qvel[6..].iter_mut().enumerate() {
        *rate = 0.05 * (j as f32 + 1.0);
    }
    let ant = Ant::at(&physics(), &qpos, &qvel);
    assert!((ant.heading() - f64::from(yaw)).abs() < 1e-5, "{}", ant.heading());
    // MuJoCo's free joint: linear velocity in the world, angular in the torso's frame.
    let (linvel, angvel) = ant.torso_velocity();
    let turned = rapier3d::prelude::Rotation::from_rotation_z(yaw) * rapier3d::prelude::Vector::new(0.4, -0.1, 0.25);
    assert!((linvel - rapier3d::prelude::Vector::new(0.3, -0.2, 0.1)).abs().max_element() < 1e-5, "{linvel:?}");
    assert!((angvel - turned).abs().max_element() < 1e-5, "world ω = R ω_body: {angvel:?} against {turned:?}");
    let mut proprio = [0.0; 27];
    ant.write_proprio(&mut proprio);
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4);
    assert!(close(&proprio[..13], &qpos[2..]), "{:?}", &proprio[..13]);
    assert!(close(&proprio[13..], &qvel), "{:?}", &proprio[13..]);
}

/// `[env]`'s mass, inertia and damping reach the physics.
#[test]
fn the_ants_mass_inertia_and_damping_follow_the_config() {
    let base = Ant::at(&physics(), &init_qpos(), &[0.0; 14]);
    assert!((base.mass() - 0.9109).abs() < 1e-3, "density 5: {} kg", base.mass());
    assert_eq!(base.damping(), [ant::JOINT_DAMPING; ant::JOINTS]);
    assert_eq!(base.torso_damping(), [0.0; 6], "the free torso is undamped, as the XML's root");
    let heavy = Ant::at(&RobotPhysics { mass_scale: 1.5, ..physics() }, &init_qpos(), &[0.0; 14]);
    assert!((heavy.mass() - 1.5 * base.mass()).abs() < 1e-4);
    let inert = Ant::at(&RobotPhysics { inertia_scale: 1.5, joint_damping: 2.0, ..physics() }, &init_qpos(), &[0.0; 14]);
    assert!((inert.mass() - base.mass()).abs() < 1e-6);
    // Each body's own inertia ×1.5; the torso's fixed leg capsules add their offset terms
    // (mass × distance²), which a mass change scales and an inertia change does not.
    let ratio = inert.body_inertias()[1] / base.body_inertias()[1];
    assert!((ratio - rapier3d::prelude::Vector::splat(1.5)).abs().max_element() < 1e-4, "{ratio:?}");
    let torso = inert.torso_inertia() / base.torso_inertia();
    assert!(torso.min_element() > 1.2 && torso.max_element() < 1.5, "{torso:?}");
    assert_eq!(inert.damping(), [2.0; ant::JOINTS]);
}

/// `scaled_bodies` and `damped_joints` count the model file's bodies and joints: six
/// bodies are the torso, the front left leg's three and the front right leg's first two
/// (its fixed capsule, part of the torso's rigid body here, and its thigh); one joint is
/// the first hip.
/// A mass change leaves the inertia, and an inertia change the mass, as MuJoCo's do.
#[test]
fn ant_changes_only_the_bodies_and_joints_it_counts() {
    let base = Ant::at(&physics(), &init_qpos(), &[0.0; 14]);
    let (m0, i0) = (base.body_masses(), base.body_inertias());
    let heavy = Ant::at(&RobotPhysics { mass_scale: 1.5, scaled_bodies: 6, ..physics() }, &init_qpos(), &[0.0; 14]);
    let m = heavy.body_masses();
    // Rigid bodies: torso, then (thigh, shin) of legs 1–4.
    for (i, want) in [(1, 1.5), (2, 1.5), (3, 1.5), (4, 1.0), (5, 1.0), (6, 1.0), (7, 1.0), (8, 1.0)] {
        assert!((m[i] / m0[i] - want).abs() < 1e-5, "body {i}: {} against {}", m[i], m0[i]);
    }
    // The torso: its sphere and the front legs' capsules ×1.5, the back two as they were; a
    // capsule from the centre to the hip weighs as much as a thigh.
    let capsule = m0[1];
    assert!((m[0] - (1.5 * m0[0] - capsule)).abs() < 1e-5, "torso {} against {}", m[0], m0[0]);
    assert!((heavy.body_inertias()[4] - i0[4]).abs().max_element() < 1e-6, "a mass change leaves an unscaled body alone");
    let stiff = Ant::at(&RobotPhysics { inertia_scale: 1.3, scaled_bodies: 6, ..physics() }, &init_qpos(), &[0.0; 14]);
    assert_eq!(stiff.body_masses(), m0, "an inertia change leaves the masses");
    let i = stiff.body_inertias();
    assert!((i[1] / i0[1] - rapier3d::prelude::Vector::splat(1.3)).abs().max_element() < 1e-4, "the first thigh ×1.3");
    assert!((i[4] - i0[4]).abs().max_element() < 1e-7, "the second shin as it was");
    let damped = Ant::at(&RobotPhysics { joint_damping: 1.5, damped_joints: 1, ..physics() }, &init_qpos(), &[0.0; 14]);
    let mut want = [ant::JOINT_DAMPING; ant::JOINTS];
    want[0] = 1.5;
    assert_eq!(damped.damping(), want, "the first hip alone");
}

/// Every `[env]` key of the ant reaches its env, and each range is drawn per episode; on a
/// floor without friction the trot goes nowhere.
#[test]
fn ant_gathers_env_overrides_and_ranges_are_applied() {
    use praxis_proto::config::{EnvConfig, EnvRandomize};
    let default = gather_env::<Ant>(Task::AntGather, &EnvConfig::default(), 1).unwrap();
    assert_eq!((*default.physics(), default.params().max_steps), (physics(), 5_000));
    assert!(gather_env::<Ant>(Task::SnakeGather, &EnvConfig::default(), 1).is_none(), "the snake's task is not the ant's");
    let set = EnvConfig {
        mass_scale: Some(1.5),
        inertia_scale: Some(1.2),
        joint_damping: Some(1.3),
        floor_friction: Some(0.0),
        substeps: Some(3),
        ..Default::default()
    };
    set.check(Task::AntGather).unwrap();
    let env = gather_env::<Ant>(Task::AntGather, &set, 1).unwrap();
    let want = RobotPhysics { mass_scale: 1.5, inertia_scale: 1.2, joint_damping: 1.3, friction: 0.0, substeps: 3, ..physics() };
    assert_eq!(*env.physics(), want);
    let trot_for = |physics: &RobotPhysics| {
        let mut ant = Ant::at(physics, &init_qpos(), &[0.0; 14]);
        let start = ant.com_xy();
        for t in 0..500 {
            ant.step(&trot(t)).unwrap();
        }
        ant.com_xy()[0] - start[0]
    };
    let (grip, ice) = (trot_for(&physics()), trot_for(&RobotPhysics { friction: 0.0, ..physics() }));
    assert!(grip > 1.0 && ice.abs() < 0.2 * grip, "5 s of trot: {grip:.3} m with friction 1, {ice:.3} m with none");
    let ranged = EnvConfig {
        randomize: EnvRandomize { floor_friction: Some([0.5, 1.5]), mass_scale: Some([1.0, 1.5]), ..Default::default() },
        ..Default::default()
    };
    ranged.check(Task::AntGather).unwrap();
    let draws = |seed| {
        let mut env = gather_env::<Ant>(Task::AntGather, &ranged, seed).unwrap();
        let mut obs = vec![0.0f32; env.obs_dim()];
        (0..3)
            .map(|_| {
                env.reset(&mut obs);
                *env.physics()
            })
            .collect::<Vec<_>>()
    };
    let drawn = draws(4);
    assert_eq!(drawn, draws(4));
    assert_ne!(drawn[0].friction, drawn[1].friction);
    assert!(drawn.iter().all(|p| (0.5..=1.5).contains(&p.friction) && (1.0..=1.5).contains(&p.mass_scale)));
}

#[test]
#[ignore = "a measurement: cargo test -p praxis-actor --lib ant_substeps -- --ignored --nocapture"]
fn ant_substeps() {
    for iterations in [4, 2, 1] {
        for substeps in [8, 4, 2, 1] {
            let physics = RobotPhysics { substeps, ..physics() };
            let mut ant = Ant::at(&physics, &init_qpos(), &[0.0; 14]);
            ant.set_solver_iterations(iterations);
            let (start, clock) = (ant.com_xy(), std::time::Instant::now());
            let mut fell = false;
            for t in 0..1_000 {
                ant.step(&trot(t)).unwrap();
                fell |= ant.fallen();
            }
            let us = clock.elapsed().as_secs_f64() * 1e6 / 1_000.0;
            let mut rest = Ant::at(&physics, &init_qpos(), &[0.0; 14]);
            rest.set_solver_iterations(iterations);
            for _ in 0..3_000 {
                rest.step(&[0.0; ant::JOINTS]).unwrap();
            }
            let end = ant.com_xy();
            println!(
                "substeps {substeps} × {iterations} iterations: trot ({:.3}, {:.3}) m{}, rest height {:.4}, {us:.1} µs per env step",
                end[0] - start[0],
                end[1] - start[1],
                if fell { " (fell)" } else { "" },
                rest.torso_position().z
            );
        }
    }
}
