use super::gather::{GatherEnv, GatherParams, Object, collect, place_objects, readings};
use super::snake::SUBSTEPS as SNAKE_SUBSTEPS;
use super::snake::{self, Snake, serpentine};
use super::*;
use crate::env::{Env, EpisodeEnd};
use rapier3d::prelude::Vector;

fn physics(substeps: usize) -> RobotPhysics {
    RobotPhysics::new(0.05, substeps, 0.0, 0.0)
}

#[test]
fn fluid_forces_match_the_formula_written_out() {
    let b = [1.2, 0.2, 0.25];
    let (rho, mu) = (4000.0, 0.1);
    let (v, w) = ([0.3, -1.5, 0.2], [0.1, 0.0, -2.0]);
    let (f, t) = fluid_force(b, rho, mu, v, w);
    let pi = std::f64::consts::PI;
    let d = (1.2 + 0.2 + 0.25) / 3.0;
    let expected_f = [
        -3.0 * pi * d * mu * 0.3 - 0.5 * rho * 0.2 * 0.25 * 0.3 * 0.3,
        -3.0 * pi * d * mu * -1.5 + 0.5 * rho * 1.2 * 0.25 * 1.5 * 1.5,
        -3.0 * pi * d * mu * 0.2 - 0.5 * rho * 1.2 * 0.2 * 0.2 * 0.2,
    ];
    let expected_t = [
        -pi * d * d * d * mu * 0.1 - rho * 1.2 * (0.2f64.powi(4) + 0.25f64.powi(4)) * 0.1 * 0.1 / 64.0,
        0.0,
        -pi * d * d * d * mu * -2.0 + rho * 0.25 * (1.2f64.powi(4) + 0.2f64.powi(4)) * 4.0 / 64.0,
    ];
    for i in 0..3 {
        assert!((f[i] - expected_f[i]).abs() < 1e-9, "force {i}: {} vs {}", f[i], expected_f[i]);
        assert!((t[i] - expected_t[i]).abs() < 1e-9, "torque {i}: {} vs {}", t[i], expected_t[i]);
    }
    // A rod is dragged far harder across its length than along it.
    let rod = inertia_box(1.0, [0.002, 0.1, 0.1]);
    assert!(
        fluid_force(rod, rho, mu, [0.0, 1.0, 0.0], [0.0; 3]).0[1].abs()
            > 5.0 * fluid_force(rod, rho, mu, [1.0, 0.0, 0.0], [0.0; 3]).0[0].abs()
    );
}

#[test]
fn the_inertia_box_of_a_box_is_the_box() {
    let (m, s) = (3.0, [1.0, 0.4, 0.2]);
    let inertia = [m * (s[1] * s[1] + s[2] * s[2]) / 12.0, m * (s[0] * s[0] + s[2] * s[2]) / 12.0, m * (s[0] * s[0] + s[1] * s[1]) / 12.0];
    for (got, want) in inertia_box(m, inertia).iter().zip(s) {
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }
}

#[test]
fn capsule_inertia_matches_parry() {
    let (mass, inertia) = snake::capsule_inertia(1000.0, 1.0, 0.1);
    let parry = rapier3d::prelude::MassProperties::from_capsule(1000.0, Vector::new(-0.5, 0.0, 0.0), Vector::new(0.5, 0.0, 0.0), 0.1);
    assert!((f64::from(parry.mass()) - mass).abs() / mass < 1e-5, "{} vs {mass}", parry.mass());
    let mut ours = inertia;
    let p = parry.principal_inertia();
    let mut theirs = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
    ours.sort_by(f64::total_cmp);
    theirs.sort_by(f64::total_cmp);
    for (a, b) in ours.iter().zip(theirs) {
        assert!((a - b).abs() / a < 1e-4, "{ours:?} vs {theirs:?}");
    }
}

#[test]
fn the_snake_at_rest_stays_at_rest_for_10000_steps() {
    let mut at_rest = Snake::at(&physics(SNAKE_SUBSTEPS), [0.0; 7], [0.0; 7]);
    let mut noisy = Snake::build(&physics(SNAKE_SUBSTEPS), &mut Rng::new(3));
    let fastest = |s: &Snake| s.qvel().iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let start = fastest(&noisy);
    for _ in 0..10_000 {
        at_rest.step(&[0.0; 4]).unwrap();
        noisy.step(&[0.0; 4]).unwrap();
    }
    let (q, v) = (at_rest.qpos(), at_rest.qvel());
    assert!(q.iter().chain(&v).all(|x| x.abs() < 1e-4), "drifted: qpos {q:?} qvel {v:?}");
    // The reset's velocity noise slows in the medium; nothing explodes.
    assert!(fastest(&noisy) < 0.5 * start, "{:?} from {start}", noisy.qvel());
    assert!(at_rest.off_plane().max(noisy.off_plane()) < 1e-3, "left the plane: {} {}", at_rest.off_plane(), noisy.off_plane());
    for k in 0..snake::JOINTS {
        assert!(noisy.qpos()[3 + k].abs() <= snake::JOINT_LIMIT + 0.01);
    }
}

fn gait_displacement(substeps: usize, steps: u32) -> (f64, f64) {
    gait_displacement_with(substeps, snake::SOLVER_ITERATIONS, steps)
}

fn gait_displacement_with(substeps: usize, iterations: usize, steps: u32) -> (f64, f64) {
    let mut s = Snake::at(&physics(substeps), [0.0; 7], [0.0; 7]);
    s.set_solver_iterations(iterations);
    let start = s.com_xy();
    for t in 0..steps {
        s.step(&serpentine(t)).unwrap();
    }
    let end = s.com_xy();
    (end[0] - start[0], end[1] - start[1])
}

#[test]
fn a_serpentine_moves_the_snake_forward() {
    let (dx, dy) = gait_displacement(SNAKE_SUBSTEPS, 400);
    let mut s = Snake::at(&physics(SNAKE_SUBSTEPS), [0.0; 7], [0.0; 7]);
    for t in 0..400 {
        s.step(&serpentine(t)).unwrap();
    }
    assert!(s.off_plane() < 1e-3, "a gait left the plane by {}", s.off_plane());
    println!("serpentine: 20 s moved the snake ({dx:.3}, {dy:.3}) m");
    assert!(dx > 1.5 && dy.abs() < 0.5 * dx, "moved ({dx}, {dy}) m");
}

#[test]
#[ignore = "a measurement: cargo test -p praxis-actor --release substep_convergence -- --ignored --nocapture"]
fn substep_convergence() {
    for iterations in [4, 2, 1] {
        for substeps in [50, 25, 10, 5, 2] {
            let start = std::time::Instant::now();
            let d = gait_displacement_with(substeps, iterations, 400);
            let us = start.elapsed().as_secs_f64() * 1e6 / 400.0;
            println!("substeps {substeps} × {iterations} iterations: ({:.4}, {:.4}) m, {us:.1} µs per env step", d.0, d.1);
        }
    }
}

/// rllab's `get_readings`, line by line: farthest first, each overwriting its bin.
fn rllab_readings(objects: &[Object], xy: [f64; 2], ori: f64, p: &GatherParams) -> (Vec<f32>, Vec<f32>) {
    use std::f64::consts::PI;
    let (mut apples, mut bombs) = (vec![0.0f32; p.bins], vec![0.0f32; p.bins]);
    let mut sorted = objects.to_vec();
    sorted.sort_by(|a, b| {
        let da = (a.x - xy[0]).powi(2) + (a.y - xy[1]).powi(2);
        let db = (b.x - xy[0]).powi(2) + (b.y - xy[1]).powi(2);
        db.total_cmp(&da)
    });
    let bin_res = p.sensor_span / p.bins as f64;
    for o in sorted {
        let dist = ((o.y - xy[1]).powi(2) + (o.x - xy[0]).powi(2)).sqrt();
        if dist > p.sensor_range {
            continue;
        }
        let mut angle = (o.y - xy[1]).atan2(o.x - xy[0]) - ori;
        angle = angle.rem_euclid(2.0 * PI);
        if angle > PI {
            angle -= 2.0 * PI;
        }
        if angle < -PI {
            angle += 2.0 * PI;
        }
        let half_span = p.sensor_span * 0.5;
        if angle.abs() > half_span {
            continue;
        }
        let bin = ((angle + half_span) / bin_res) as usize;
        let intensity = (1.0 - dist / p.sensor_range) as f32;
        if o.apple { apples[bin] = intensity } else { bombs[bin] = intensity }
    }
    (apples, bombs)
}

#[test]
fn sensor_readings_match_rllab_on_hand_placed_and_random_objects() {
    let p = GatherParams::hippo(8000);
    let apple = |x, y| Object { x, y, apple: true };
    let bomb = |x, y| Object { x, y, apple: false };
    // Heading +x: straight ahead is the start of bin 5; to the left (+y) is bin 7.
    let hand = [apple(3.0, 0.0), apple(1.5, 0.0), bomb(0.0, 2.0), bomb(-4.0, -0.1), apple(0.0, 7.0), bomb(2.0, 2.0)];
    let (mut a, mut b) = (vec![0.0; 10], vec![0.0; 10]);
    readings(&hand, [0.0, 0.0], 0.0, &p, &mut a, &mut b);
    assert_eq!(a[5], 0.75, "the nearer apple ahead wins bin 5: {a:?}");
    assert_eq!(b[7], (1.0 - 2.0 / 6.0) as f32, "{b:?}");
    assert!((b[6] - (1.0 - 8f64.sqrt() / 6.0) as f32).abs() < 1e-7, "{b:?}");
    assert!((b[0] - (1.0 - (16.01f64).sqrt() / 6.0) as f32).abs() < 1e-7, "behind, just right of −π: {b:?}");
    assert_eq!(a.iter().filter(|&&v| v > 0.0).count(), 1, "the apple 7 away is out of range: {a:?}");
    assert_eq!((a.clone(), b.clone()), rllab_readings(&hand, [0.0, 0.0], 0.0, &p));
    let mut rng = Rng::new(11);
    for _ in 0..500 {
        let objects = place_objects(&p, &mut rng);
        let xy = [rng.range(-6.0, 6.0), rng.range(-6.0, 6.0)];
        let ori = rng.range(-20.0, 20.0);
        readings(&objects, xy, ori, &p, &mut a, &mut b);
        assert_eq!((a.clone(), b.clone()), rllab_readings(&objects, xy, ori, &p), "at {xy:?} heading {ori}");
    }
}

#[test]
fn objects_sit_on_distinct_cells_of_rllabs_grid() {
    let p = GatherParams::hippo(8000);
    assert_eq!(p.cells().len(), 35, "{{−6, …, 4}}² without the origin");
    let objects = place_objects(&p, &mut Rng::new(5));
    assert_eq!((objects.iter().filter(|o| o.apple).count(), objects.len()), (8, 16));
    for (i, o) in objects.iter().enumerate() {
        assert!([-6.0, -4.0, -2.0, 0.0, 2.0, 4.0].contains(&o.x) && [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0].contains(&o.y), "{o:?}");
        assert!(o.x != 0.0 || o.y != 0.0);
        assert!(objects[..i].iter().all(|p| (p.x, p.y) != (o.x, o.y)), "{o:?} twice");
    }
}

#[test]
fn an_apple_gives_one_once_and_a_bomb_takes_one() {
    let mut objects =
        vec![Object { x: 0.5, y: 0.0, apple: true }, Object { x: -0.5, y: 0.5, apple: false }, Object { x: 4.0, y: 0.0, apple: true }];
    assert_eq!(collect(&mut objects, [0.9, 0.0], 1.0), 1.0);
    assert_eq!(objects.len(), 2);
    assert_eq!(collect(&mut objects, [0.9, 0.0], 1.0), 0.0, "a collected apple is gone");
    assert_eq!(collect(&mut objects, [-0.5, 0.0], 1.0), -1.0);
    assert_eq!(collect(&mut objects, [3.0, 0.0], 1.0), 0.0, "exactly at the catch range is not caught");
    assert_eq!(objects, [Object { x: 4.0, y: 0.0, apple: true }]);

    // In the env: an apple under the snake is collected on the first step, and the last
    // object ends the episode.
    let mut env = GatherEnv::<Snake>::new(physics(SNAKE_SUBSTEPS), GatherParams::hippo(8000), 1);
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(&mut obs);
    let com = env.robot().com_xy();
    env.set_objects(vec![Object { x: com[0] + 0.3, y: com[1], apple: true }, Object { x: 5.0, y: 5.0, apple: false }]);
    let outcome = env.step(&[0.0; 4], &mut obs).unwrap();
    assert_eq!((outcome.reward, outcome.end), (1.0, None));
    assert_eq!(env.objects().len(), 1);
    env.set_objects(vec![Object { x: com[0], y: com[1] - 0.2, apple: false }]);
    let outcome = env.step(&[0.0; 4], &mut obs).unwrap();
    assert_eq!((outcome.reward, outcome.end), (-1.0, Some(EpisodeEnd::Finished)));
}

/// The bits of 200 steps of `env` under `gait` from its reset: every observation and reward.
pub(super) fn episode_bits<R: Robot>(mut env: GatherEnv<R>, gait: impl Fn(u32) -> Vec<f32>) -> Vec<u32> {
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(&mut obs);
    let mut trace: Vec<u32> = obs.iter().map(|v| v.to_bits()).collect();
    for t in 0..200 {
        let outcome = env.step(&gait(t), &mut obs).unwrap();
        trace.extend(obs.iter().map(|v| v.to_bits()));
        trace.push(outcome.reward.to_bits());
    }
    trace
}

#[test]
fn the_same_seed_gives_the_same_gather_episode_bit_for_bit() {
    let run =
        |seed| episode_bits(GatherEnv::<Snake>::new(physics(SNAKE_SUBSTEPS), GatherParams::hippo(8000), seed), |t| serpentine(t).to_vec());
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

#[test]
fn the_gather_observation_is_proprioception_then_sensors() {
    let mut env = GatherEnv::<Snake>::new(physics(SNAKE_SUBSTEPS), GatherParams::hippo(8000), 2);
    let mut obs = vec![0.0; env.obs_dim()];
    assert_eq!(obs.len(), 32);
    env.reset(&mut obs);
    let (q, v) = (env.robot().qpos(), env.robot().qvel());
    assert_eq!(&obs[..5], &q[2..]);
    assert_eq!(&obs[5..12], &v);
    let (mut a, mut b) = (vec![0.0; 10], vec![0.0; 10]);
    readings(env.objects(), env.robot().com_xy(), env.robot().heading(), env.params(), &mut a, &mut b);
    assert_eq!((&obs[12..22], &obs[22..32]), (&a[..], &b[..]));
    assert!(obs[12..].iter().any(|&v| v > 0.0), "16 objects within 6 of the origin are seen");
}

#[test]
fn the_grid_has_as_many_cells_as_the_config_checks_for() {
    for range in [2.0, 3.0, 6.0, 7.5, 10.0, 40.0] {
        let params = GatherParams { activity_range: range, ..GatherParams::hippo(10) };
        assert_eq!(params.cells().len() as u64, praxis_proto::registry::gather_cells(range), "activity_range {range}");
    }
}

/// The snake's qpos after 20 serpentine steps of a fresh `snake_gather` env with `env`.
fn qpos_after_gait(env: &EnvConfig) -> [f32; 7] {
    let mut gather = gather_env::<snake::Snake>(Task::SnakeGather, env, 5).unwrap();
    let mut obs = vec![0.0; gather.obs_dim()];
    gather.reset(&mut obs);
    for t in 0..20 {
        gather.step(&serpentine(t), &mut obs).unwrap();
    }
    gather.robot().qpos()
}

#[test]
fn every_gather_env_override_is_applied() {
    let set = EnvConfig {
        step_s: Some(0.02),
        substeps: Some(5),
        mass_scale: Some(2.0),
        inertia_scale: Some(3.0),
        joint_damping: Some(1.5),
        apples: Some(3),
        bombs: Some(5),
        activity_range: Some(10.0),
        max_steps: Some(7),
        ..Default::default()
    };
    set.check(Task::SnakeGather).unwrap();
    let default = gather_env::<snake::Snake>(Task::SnakeGather, &EnvConfig::default(), 1).unwrap();
    assert_eq!(*default.physics(), physics(SNAKE_SUBSTEPS));
    assert_eq!(*default.params(), GatherParams::hippo(8000));
    let mut env = gather_env::<snake::Snake>(Task::SnakeGather, &set, 1).unwrap();
    assert_eq!(*env.physics(), RobotPhysics { step_s: 0.02, mass_scale: 2.0, inertia_scale: 3.0, joint_damping: 1.5, ..physics(5) });
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(&mut obs);
    assert!((env.robot().mass() - 2.0 * default.robot().mass()).abs() < 1e-3, "mass_scale scales the links' mass");
    let apples = env.objects().iter().filter(|o| o.apple).count();
    assert_eq!((apples, env.objects().len()), (3, 8));
    assert_eq!(env.params().cells().len(), 99, "activity_range 10: {{−10, −8, …, 8}}², less the origin");
    assert!(env.objects().iter().all(|o| (-10.0..=8.0).contains(&o.x) && (-10.0..=8.0).contains(&o.y)));
    let ends: Vec<_> = (0..7).map(|_| env.step(&[0.0; 4], &mut obs).unwrap().end).collect();
    assert_eq!(ends[..6], [None; 6]);
    assert_eq!(ends[6], Some(EpisodeEnd::TimeLimit), "max_steps truncates");
    // Each physical constant changes the motion on its own.
    let base = qpos_after_gait(&EnvConfig::default());
    for (name, env) in [
        ("step_s", EnvConfig { step_s: Some(0.04), ..Default::default() }),
        ("substeps", EnvConfig { substeps: Some(5), ..Default::default() }),
        ("mass_scale", EnvConfig { mass_scale: Some(2.0), ..Default::default() }),
        ("inertia_scale", EnvConfig { inertia_scale: Some(3.0), ..Default::default() }),
        ("joint_damping", EnvConfig { joint_damping: Some(5.0), ..Default::default() }),
        ("scaled_bodies", EnvConfig { mass_scale: Some(2.0), scaled_bodies: Some(2), ..Default::default() }),
        ("damped_joints", EnvConfig { joint_damping: Some(5.0), damped_joints: Some(1), ..Default::default() }),
    ] {
        let moved = qpos_after_gait(&env);
        let change = moved.iter().zip(&base).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(change > 1e-3, "{name}: qpos changed by only {change}");
    }
    // Observation noise: the same episode, observed with noise.
    let noisy = EnvConfig { obs_noise: Some(0.1), ..Default::default() };
    let (mut clean, mut noised) = (
        gather_env::<snake::Snake>(Task::SnakeGather, &EnvConfig::default(), 3).unwrap(),
        gather_env::<snake::Snake>(Task::SnakeGather, &noisy, 3).unwrap(),
    );
    let (mut a, mut b) = (vec![0.0; 32], vec![0.0; 32]);
    clean.reset(&mut a);
    noised.reset(&mut b);
    assert_eq!(clean.robot().qpos(), noised.robot().qpos());
    let rms = (a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum::<f32>() / 32.0).sqrt();
    assert!((0.05..0.2).contains(&rms), "obs_noise 0.1 gives noise of rms {rms}");
}

#[test]
fn gather_ranges_are_drawn_per_episode_reproducibly() {
    let env = EnvConfig {
        randomize: praxis_proto::config::EnvRandomize {
            mass_scale: Some([0.5, 2.0]),
            inertia_scale: Some([1.0, 3.0]),
            joint_damping: Some([0.0, 4.0]),
            ..Default::default()
        },
        ..Default::default()
    };
    env.check(Task::SnakeGather).unwrap();
    let episodes = |seed| {
        let mut gather = gather_env::<snake::Snake>(Task::SnakeGather, &env, seed).unwrap();
        let mut obs = vec![0.0; 32];
        (0..4)
            .map(|_| {
                gather.reset(&mut obs);
                *gather.physics()
            })
            .collect::<Vec<_>>()
    };
    let drawn = episodes(9);
    assert_eq!(drawn, episodes(9), "the same seed draws the same episodes");
    assert_ne!(drawn[0], drawn[1], "each episode draws its own");
    for p in &drawn {
        assert!((0.5..=2.0).contains(&p.mass_scale) && (1.0..=3.0).contains(&p.inertia_scale) && (0.0..=4.0).contains(&p.joint_damping));
    }
}

/// `scaled_bodies` counts the snake's links from the head, MuJoCo's body order; a mass
/// change leaves the inertia (so the fluid's inertia box shrinks), as MuJoCo's `body_mass`.
#[test]
fn the_snake_changes_only_the_links_it_counts() {
    let base = Snake::at(&physics(SNAKE_SUBSTEPS), [0.0; 7], [0.0; 7]);
    let heavy = Snake::at(&RobotPhysics { mass_scale: 1.5, scaled_bodies: 2, ..physics(SNAKE_SUBSTEPS) }, [0.0; 7], [0.0; 7]);
    let (m0, m) = (base.link_masses(), heavy.link_masses());
    for k in 0..snake::LINKS {
        let want = if k < 2 { 1.5 } else { 1.0 };
        assert!((m[k] / m0[k] - want).abs() < 1e-5, "link {k}: {} against {}", m[k], m0[k]);
    }
    let (b0, b) = (base.inertia_boxes(), heavy.inertia_boxes());
    assert!(b[0].iter().zip(&b0[0]).all(|(x, y)| (x / y - 1.5f64.powf(-0.5)).abs() < 1e-9), "{:?} against {:?}", b[0], b0[0]);
    assert_eq!(b[2], b0[2], "an unscaled link's box");
    // Centres at x = 1, 0, −1, −2, −3: the mean −1, weighted by 1.5 for the first two −0.75.
    assert!((base.com_xy()[0] + 1.0).abs() < 1e-5 && (heavy.com_xy()[0] + 0.75).abs() < 1e-5, "{:?}", heavy.com_xy());
    let stiff = Snake::at(&RobotPhysics { inertia_scale: 1.5, scaled_bodies: 2, ..physics(SNAKE_SUBSTEPS) }, [0.0; 7], [0.0; 7]);
    assert_eq!(stiff.link_masses(), m0, "an inertia change leaves the masses");
    assert!(stiff.inertia_boxes()[1].iter().zip(&b0[1]).all(|(x, y)| (x / y - 1.5f64.sqrt()).abs() < 1e-9));
    assert_eq!(stiff.inertia_boxes()[4], b0[4]);
}

#[test]
fn out_of_range_gather_overrides_are_refused_naming_them() {
    let refused = |env: EnvConfig, field: &str| {
        let text = env.check(Task::SnakeGather).unwrap_err().to_string();
        assert!(text.contains(&format!("{field} = ")), "{field}: {text}");
    };
    refused(EnvConfig { mass_scale: Some(0.0), ..Default::default() }, "env.mass_scale");
    refused(EnvConfig { inertia_scale: Some(11.0), ..Default::default() }, "env.inertia_scale");
    refused(EnvConfig { joint_damping: Some(f64::NAN), ..Default::default() }, "env.joint_damping");
    refused(EnvConfig { activity_range: Some(50.0), ..Default::default() }, "env.activity_range");
    refused(EnvConfig { apples: Some(0), bombs: Some(0), ..Default::default() }, "env.apples");
    refused(EnvConfig { apples: Some(20), bombs: Some(20), ..Default::default() }, "env.apples");
    refused(EnvConfig { max_steps: Some(20_001), ..Default::default() }, "env.max_steps");
    refused(EnvConfig { object_friction: Some(0.5), ..Default::default() }, "env.object_friction");
    refused(EnvConfig { max_speed: Some(0.5), ..Default::default() }, "env.max_speed");
    refused(EnvConfig { floor_friction: Some(0.5), ..Default::default() }, "env.floor_friction");
    refused(EnvConfig { scaled_bodies: Some(6), ..Default::default() }, "env.scaled_bodies");
    refused(EnvConfig { damped_joints: Some(5), ..Default::default() }, "env.damped_joints");
    refused(EnvConfig { scaled_bodies: Some(0), ..Default::default() }, "env.scaled_bodies");
    EnvConfig { scaled_bodies: Some(13), damped_joints: Some(8), ..Default::default() }.check(Task::AntGather).unwrap();
    assert!(EnvConfig { scaled_bodies: Some(14), ..Default::default() }.check(Task::AntGather).is_err());
    // The ant takes floor friction, in range; a manipulation task does not.
    let friction = EnvConfig { floor_friction: Some(0.5), ..Default::default() };
    friction.check(Task::AntGather).unwrap();
    assert!(
        EnvConfig { floor_friction: Some(-1.0), ..Default::default() }
            .check(Task::AntGather)
            .unwrap_err()
            .to_string()
            .contains("env.floor_friction = ")
    );
    assert!(friction.check(Task::SlipperyPush).unwrap_err().to_string().contains("env.floor_friction = "));
    // And Gather's constants are refused for the manipulation tasks and reach.
    let apples = EnvConfig { apples: Some(3), ..Default::default() };
    assert!(apples.check(Task::SlipperyPush).unwrap_err().to_string().contains("env.apples = "));
    assert!(apples.check(Task::Reach).is_err());
    // 20 apples and 15 bombs fill the 35 cells of the default arena exactly.
    EnvConfig { apples: Some(20), bombs: Some(15), max_steps: Some(20_000), ..Default::default() }.check(Task::SnakeGather).unwrap();
}
