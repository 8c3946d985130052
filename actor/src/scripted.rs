//! Scripted demonstration controllers: proportional control on (waypoint − gripper) with
//! gain 10, phase machines, and smooth coloured noise on xyz so the demonstrations cover
//! more than one path. They read the simulation's privileged [`State`]; the policies they
//! teach see only observations.

use rapier3d::prelude::Vector;

use crate::tasks::{HOOK_TIP_CENTRE, HOOK_TIP_HALF, ManipulationEnv, State, Task};
use praxis_policy::rng::Rng;

/// Proportional gain: action units per metre of position error.
pub const GAIN: f32 = 10.0;
/// Standard deviation of the coloured noise added to the xyz commands.
pub const NOISE_STD: f32 = 0.2;
/// AR(1) coefficient of the noise: consecutive steps are strongly correlated (smooth).
const NOISE_CORRELATION: f32 = 0.9;

const OPEN: f32 = 1.0;
const CLOSE: f32 = -1.0;

/// Smooth per-axis noise: x_{t+1} = ρ x_t + sqrt(1 − ρ²) σ ε.
#[derive(Debug, Clone)]
pub struct ColouredNoise {
    state: [f32; 3],
    rng: Rng,
    std: f32,
}

impl ColouredNoise {
    pub fn new(seed: u64, std: f32) -> Self {
        let mut noise = Self { state: [0.0; 3], rng: Rng::new(seed), std };
        for axis in 0..3 {
            noise.state[axis] = noise.rng.normal() as f32 * std;
        }
        noise
    }

    pub fn sample(&mut self) -> [f32; 3] {
        let innovation = (1.0 - NOISE_CORRELATION * NOISE_CORRELATION).sqrt() * self.std;
        for axis in 0..3 {
            self.state[axis] = NOISE_CORRELATION * self.state[axis] + innovation * self.rng.normal() as f32;
        }
        self.state
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Approach,
    Descend,
    Grasp,
    Lift,
    Carry,
    Lower,
    Release,
    Push,
    Retreat,
    Position,
    Pull,
}

/// What a task's scripted controller does: the one place a task gets its controller.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Controller {
    Push,
    /// Pick the cube and place it at the goal, released from `height` above the table
    /// (or, `on_goal`, 3.5 cm above the goal's height: onto the big cube).
    PickAndPlace {
        height: f32,
        on_goal: bool,
    },
    Hook,
}

impl Controller {
    fn of(task: Task) -> Result<Self, String> {
        Ok(match task {
            Task::SlipperyPush => Self::Push,
            Task::TableCleanup => Self::PickAndPlace { height: 0.07, on_goal: false },
            Task::PyramidStack => Self::PickAndPlace { height: 0.035, on_goal: true },
            Task::ComplexHook => Self::Hook,
            other => return Err(format!("task {other} has no scripted controller")),
        })
    }
}

/// A scripted controller for one task.
#[derive(Debug, Clone)]
pub struct Scripted {
    controller: Controller,
    phase: Phase,
    phase_steps: u32,
    noise: ColouredNoise,
}

impl Scripted {
    /// The controller of `task`; a task without one is an error naming it.
    pub fn new(task: Task, seed: u64) -> Result<Self, String> {
        Ok(Self { controller: Controller::of(task)?, phase: Phase::Approach, phase_steps: 0, noise: ColouredNoise::new(seed, NOISE_STD) })
    }

    /// Call at every episode start.
    pub fn reset(&mut self) {
        self.phase = Phase::Approach;
        self.phase_steps = 0;
    }

    fn enter(&mut self, phase: Phase) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_steps = 0;
        }
    }

    /// The action for the env's current state.
    pub fn act(&mut self, env: &ManipulationEnv) -> [f32; 4] {
        self.act_labelled(env).0
    }

    /// The action for the env's current state (noise included, as [`Scripted::act`]) and
    /// the expert's label for the state: the same command without the noise. One call
    /// advances the phase machine once. DAgger labels the states a learner's policy visits
    /// with the second.
    pub fn act_labelled(&mut self, env: &ManipulationEnv) -> ([f32; 4], [f32; 4]) {
        let state = env.state();
        self.phase_steps += 1;
        let (target, grip, max_speed) = match self.controller {
            Controller::Push => self.push(&state),
            Controller::PickAndPlace { height, on_goal } => {
                self.pick_and_place(&state, if on_goal { state.goal.z + height } else { height })
            }
            Controller::Hook => self.hook(&state),
        };
        // Full noise on the gross motions, a tenth of it where millimetres matter.
        let fine = matches!(self.phase, Phase::Descend | Phase::Grasp | Phase::Lower | Phase::Release | Phase::Retreat);
        let noise_scale = if fine {
            0.1
        } else if matches!(self.phase, Phase::Push | Phase::Pull) {
            0.2
        } else {
            1.0
        };
        let noise = self.noise.sample().map(|n| n * noise_scale);
        let (mut action, mut label) = ([0.0; 4], [0.0; 4]);
        // The same gain in every variant: a controller tuned on the source task.
        let command = (target - state.gripper) * GAIN;
        let command = if command.length() > max_speed { command * (max_speed / command.length()) } else { command };
        for axis in 0..3 {
            action[axis] = (command[axis] + noise[axis]).clamp(-1.0, 1.0);
            label[axis] = command[axis].clamp(-1.0, 1.0);
        }
        action[3] = grip;
        label[3] = grip;
        (action, label)
    }

    fn push(&mut self, s: &State) -> (Vector, f32, f32) {
        let to_goal = (s.goal - s.object).truncate();
        let direction = if to_goal.length() > 1e-6 { to_goal.normalize() } else { rapier3d::prelude::Vec2::X };
        let direction = Vector::new(direction.x, direction.y, 0.0);
        let behind = s.object - direction * (s.object_half_x + 0.025);
        let safe_z = 0.12;
        let push_z = 0.025;
        match self.phase {
            Phase::Approach => {
                let target = Vector::new(behind.x, behind.y, safe_z);
                if (target - s.gripper).truncate().length() < 0.02 {
                    self.enter(Phase::Descend);
                }
                (target, CLOSE, 1.0)
            }
            Phase::Descend => {
                // Lower only once above the push point, so the fingers never land on the cube.
                let aligned = (behind - s.gripper).truncate().length() < 0.012;
                let target = Vector::new(behind.x, behind.y, if aligned { push_z } else { s.gripper.z.max(0.09) });
                if s.gripper.z < push_z + 0.008 {
                    self.enter(Phase::Push);
                }
                (target, CLOSE, 1.0)
            }
            Phase::Push => {
                // Steer: stay behind the cube on the line cube → goal and advance along it.
                let to_cube = (s.object - s.gripper).truncate();
                let behind_line = to_cube.dot(direction.truncate());
                let lateral = to_cube.perp_dot(direction.truncate()).abs();
                if behind_line < 0.01 || lateral > 0.03 {
                    self.enter(Phase::Retreat);
                }
                let advance = to_goal.length().min(0.06);
                let target = s.object + direction * (advance - s.object_half_x - 0.012);
                (Vector::new(target.x, target.y, push_z), CLOSE, 0.6)
            }
            _ => {
                // Retreat: up before approaching again.
                if s.gripper.z > safe_z - 0.02 {
                    self.enter(Phase::Approach);
                }
                (Vector::new(s.gripper.x, s.gripper.y, safe_z), CLOSE, 1.0)
            }
        }
    }

    fn pick_and_place(&mut self, s: &State, lift_z: f32) -> (Vector, f32, f32) {
        let above_object = Vector::new(s.object.x, s.object.y, s.object.z + 0.07);
        match self.phase {
            Phase::Approach => {
                if (above_object - s.gripper).truncate().length() < 0.025 && (above_object.z - s.gripper.z).abs() < 0.03 {
                    self.enter(Phase::Descend);
                }
                (above_object, OPEN, 1.0)
            }
            Phase::Descend => {
                if (s.object - s.gripper).truncate().length() < 0.01 && s.gripper.z < s.object.z + 0.008 {
                    self.enter(Phase::Grasp);
                } else if (s.object - s.gripper).truncate().length() > 0.03 {
                    self.enter(Phase::Approach);
                }
                (s.object, OPEN, 1.0)
            }
            Phase::Grasp => {
                if s.held {
                    self.enter(Phase::Lift);
                } else if self.phase_steps > 6 {
                    self.enter(Phase::Approach);
                }
                (s.object, CLOSE, 1.0)
            }
            Phase::Lift => {
                if !s.held {
                    self.enter(Phase::Approach);
                } else if s.gripper.z > lift_z - 0.025 {
                    self.enter(Phase::Carry);
                }
                (Vector::new(s.gripper.x, s.gripper.y, lift_z), CLOSE, 1.0)
            }
            Phase::Carry => {
                let target = Vector::new(s.goal.x, s.goal.y, lift_z);
                if !s.held {
                    self.enter(Phase::Approach);
                } else if (target - s.gripper).truncate().length() < 0.03 {
                    self.enter(Phase::Lower);
                }
                (target, CLOSE, 1.0)
            }
            Phase::Lower => {
                let target = Vector::new(s.goal.x, s.goal.y, s.goal.z + 0.004);
                if !s.held {
                    self.enter(Phase::Approach);
                } else if (s.gripper.z - target.z).abs() < 0.006 && (target - s.gripper).truncate().length() < 0.006 {
                    self.enter(Phase::Release);
                }
                (target, CLOSE, 1.0)
            }
            _ => {
                if self.phase_steps > 8 && !s.held {
                    self.enter(Phase::Approach);
                }
                (s.gripper, OPEN, 1.0)
            }
        }
    }

    fn hook(&mut self, s: &State) -> (Vector, f32, f32) {
        // The grasp centre holds the handle 5 cm behind the hook's centre.
        let grasp_point = s.hook - Vector::X * 0.05;
        let tip_reach = 0.05 + HOOK_TIP_CENTRE.x;
        let beyond_x = s.object.x + s.object_half_x + HOOK_TIP_HALF.x + 0.012 - tip_reach;
        let line_y = s.object.y - HOOK_TIP_CENTRE.y;
        let safe_z = 0.13;
        let table_z = 0.022;
        match self.phase {
            Phase::Approach => {
                let target = Vector::new(grasp_point.x, grasp_point.y, 0.08);
                if (target - s.gripper).truncate().length() < 0.01 && (target.z - s.gripper.z).abs() < 0.03 {
                    self.enter(Phase::Descend);
                }
                (target, OPEN, 1.0)
            }
            Phase::Descend => {
                let target = Vector::new(grasp_point.x, grasp_point.y, grasp_point.z);
                if (target - s.gripper).truncate().length() < 0.008 && s.gripper.z < table_z + 0.006 {
                    self.enter(Phase::Grasp);
                }
                (target, OPEN, 1.0)
            }
            Phase::Grasp => {
                if s.held {
                    self.enter(Phase::Lift);
                } else if self.phase_steps > 6 {
                    self.enter(Phase::Approach);
                }
                (s.gripper, CLOSE, 1.0)
            }
            Phase::Lift => {
                if s.gripper.z > safe_z - 0.02 {
                    self.enter(Phase::Position);
                }
                (Vector::new(s.gripper.x, s.gripper.y, safe_z), CLOSE, 1.0)
            }
            Phase::Position => {
                let target = Vector::new(beyond_x, line_y, safe_z);
                if (target - s.gripper).truncate().length() < 0.02 {
                    self.enter(Phase::Lower);
                }
                (target, CLOSE, 1.0)
            }
            Phase::Lower => {
                let target = Vector::new(beyond_x, line_y, table_z);
                if s.gripper.z < table_z + 0.008 && (target - s.gripper).truncate().length() < 0.01 {
                    self.enter(Phase::Pull);
                }
                (target, CLOSE, 1.0)
            }
            _ => {
                let target = Vector::new(s.goal.x + s.object_half_x + HOOK_TIP_HALF.x + 0.012 - tip_reach, line_y, table_z);
                (target, CLOSE, 0.5)
            }
        }
    }
}

/// States a learner's policy visits, labelled by the scripted expert (DAgger's data: a
/// policy cloned from demonstrations alone drifts off them and never saw how the expert
/// recovers; here it drives, and the expert, run alongside on the same states, says what it
/// would have done), where each row of a batch comes from, and the policy's signature.
pub use praxis_policy::expert::{Labelled, RolloutPolicy, RowOf};

/// Episodes of `kind`/`variant` run at once by [`expert_rollouts`], so the policy is
/// asked for a batch of actions per step.
const LANES: usize = 32;
/// The lanes' episode streams, keyed by the caller's seed. The learner's DAgger uses the
/// same tag to derive that seed from its own (`praxis_learner::skills`): the two streams
/// are keyed by different seeds. Changing either tag would change every pretrained
/// BC policy and its recorded results.
const ROLLOUT_STREAM: u64 = 0x4441_4747;

/// Runs `episodes` episodes of `kind`/`variant` (episode i's env and noise from
/// `seed` and i alone) in which each step executes, with probability `beta`, the expert's
/// own action (with its demonstration noise) and otherwise `policy`'s: `policy` maps the
/// raw observations of the episodes still running, `[n, obs_dim]`, with each row's
/// [`RowOf`], to their actions, `[n, 4]`. Returns every visited state with the expert's
/// label. A policy that returns
/// the wrong count or non-finite values is an error naming it.
pub fn expert_rollouts(
    task: Task,
    variant: crate::tasks::Variant,
    episodes: usize,
    beta: f64,
    seed: u64,
    policy: &mut RolloutPolicy<'_>,
) -> Result<Labelled, String> {
    use crate::env::Env;
    struct Lane {
        env: ManipulationEnv,
        expert: Scripted,
        rng: Rng,
        obs: Vec<f32>,
        at: RowOf,
    }
    let od = task.info().obs_dim;
    let start = |index: usize| -> Result<Lane, String> {
        let mut stream = Rng::stream(seed, ROLLOUT_STREAM, index as u64);
        let env_seed = stream.next_u64();
        let mut env = ManipulationEnv::new(task, variant, env_seed)?;
        let mut obs = vec![0.0; od];
        env.reset(&mut obs);
        Ok(Lane { env, expert: Scripted::new(task, env_seed ^ 0x5eed)?, rng: stream, obs, at: RowOf { episode: index, step: 0 } })
    };
    let mut out = Labelled { episodes, ..Labelled::default() };
    let mut lanes: Vec<Lane> = (0..episodes.min(LANES)).map(start).collect::<Result<_, _>>()?;
    let mut started = lanes.len();
    let mut batch = Vec::with_capacity(LANES * od);
    let mut rows = Vec::with_capacity(LANES);
    while !lanes.is_empty() {
        batch.clear();
        rows.clear();
        for lane in &lanes {
            batch.extend_from_slice(&lane.obs);
            rows.push(lane.at);
        }
        let actions = policy(&batch, &rows);
        if actions.len() != lanes.len() * 4 {
            return Err(format!("policy: {} action values for {} observations (4 each)", actions.len(), lanes.len()));
        }
        let mut finished = vec![false; lanes.len()];
        for (k, lane) in lanes.iter_mut().enumerate() {
            let (expert_action, label) = lane.expert.act_labelled(&lane.env);
            let action: &[f32] = if lane.rng.uniform() < beta { &expert_action } else { &actions[k * 4..(k + 1) * 4] };
            out.obs.extend_from_slice(&lane.obs);
            out.labels.extend_from_slice(&label);
            out.episode_of_row.push(lane.at.episode as u32);
            lane.at.step += 1;
            let outcome = lane.env.step(action, &mut lane.obs).map_err(|e| format!("policy action {action:?}: {e}"))?;
            if outcome.success() {
                out.successes += 1;
            }
            if outcome.ended() {
                if started < episodes {
                    *lane = start(started)?;
                    started += 1;
                } else {
                    finished[k] = true;
                }
            }
        }
        let mut k = 0;
        lanes.retain(|_| {
            k += 1;
            !finished[k - 1]
        });
    }
    Ok(out)
}

/// Runs `episodes` scripted episodes and returns the success rate.
pub fn success_rate(task: Task, variant: crate::tasks::Variant, seed: u64, episodes: usize) -> Result<f64, String> {
    use crate::env::Env;
    let mut env = ManipulationEnv::new(task, variant, seed)?;
    let mut controller = Scripted::new(task, seed ^ 0x5eed)?;
    let mut obs = vec![0.0; task.info().obs_dim];
    let mut successes = 0;
    for _ in 0..episodes {
        env.reset(&mut obs);
        controller.reset();
        loop {
            let action = controller.act(&env);
            let outcome = env.step(&action, &mut obs).expect("scripted actions are valid");
            if outcome.success() {
                successes += 1;
            }
            if outcome.ended() {
                break;
            }
        }
    }
    Ok(f64::from(successes) / episodes as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Variant;

    #[test]
    fn scripted_controllers_solve_the_source_tasks_and_do_worse_on_each_shift_but_the_papers_pyramid() {
        for kind in crate::tasks::manipulation_tasks() {
            let source = success_rate(kind, Variant::Source, 1, 100).unwrap();
            assert!(source >= 0.9, "{kind}: the scripted controller should succeed in ≥ 90 % of source episodes, got {source}");
            for variant in [Variant::Downstream, Variant::Paper] {
                let shifted = success_rate(kind, variant, 1, 100).unwrap();
                println!("{kind}: source {source:.2}, {variant} {shifted:.2}");
                if (kind, variant) == (Task::PyramidStack, Variant::Paper) {
                    // The paper's only change raises the ceiling, which the expert never
                    // reaches: its episodes are the source's, step for step.
                    assert_eq!(shifted, source, "{kind} {variant}");
                } else {
                    assert!(shifted < source - 0.1, "{kind} {variant} should be measurably harder: {shifted} vs {source}");
                }
            }
        }
    }

    #[test]
    fn expert_rollouts_follow_the_expert_at_beta_one_and_the_policy_at_zero() {
        let kind = Task::TableCleanup;
        // β = 1: the expert drives, as when it records demonstrations.
        let mut calls = 0;
        let mut idle = |obs: &[f32], _: &[RowOf]| {
            calls += 1;
            vec![0.0; obs.len() / kind.info().obs_dim * 4]
        };
        let driven = expert_rollouts(kind, Variant::Source, 40, 1.0, 7, &mut idle).unwrap();
        assert_eq!(driven.episodes, 40);
        assert!(driven.successes >= 34, "the scripted controller should solve ≥ 85 % here: {} of 40", driven.successes);
        let steps = driven.obs.len() / kind.info().obs_dim;
        assert_eq!(driven.labels.len(), steps * 4);
        assert!(calls > 0 && calls < steps, "one policy call per lockstep step, {calls} for {steps} states");
        // The labels are the noise-free commands: within [-1, 1], and the fingers open or closed.
        assert!(driven.labels.chunks(4).all(|a| a[..3].iter().all(|v| v.abs() <= 1.0) && a[3].abs() == 1.0));
        // β = 0: a policy that does nothing never succeeds, and every episode runs to its limit.
        // The policy is told each row's episode and step, and the rows say their episode.
        let mut seen = Vec::new();
        let idle_run = expert_rollouts(kind, Variant::Source, 5, 0.0, 7, &mut |obs: &[f32], rows: &[RowOf]| {
            seen.extend_from_slice(rows);
            vec![0.0; obs.len() / kind.info().obs_dim * 4]
        })
        .unwrap();
        assert_eq!(idle_run.successes, 0);
        assert_eq!(idle_run.obs.len() / kind.info().obs_dim, 5 * 50, "5 episodes of table_cleanup's 50 steps");
        for episode in 0..5 {
            let steps: Vec<usize> = seen.iter().filter(|r| r.episode == episode).map(|r| r.step).collect();
            assert_eq!(steps, (0..50).collect::<Vec<_>>(), "episode {episode}");
        }
        let rows_of = |e: u32| idle_run.episode_of_row.iter().filter(|&&x| x == e).count();
        assert_eq!((0..5).map(rows_of).collect::<Vec<_>>(), [50; 5]);
        assert_eq!(idle_run.episode_of_row, seen.iter().map(|r| r.episode as u32).collect::<Vec<_>>());
        // The same seed gives the same data.
        let again = expert_rollouts(kind, Variant::Source, 40, 1.0, 7, &mut |obs: &[f32], _: &[RowOf]| {
            vec![0.0; obs.len() / kind.info().obs_dim * 4]
        })
        .unwrap();
        assert_eq!(again, driven);
    }

    #[test]
    fn expert_rollouts_reject_a_policy_of_the_wrong_shape_or_non_finite_actions() {
        let kind = Task::SlipperyPush;
        let err = expert_rollouts(kind, Variant::Source, 3, 0.0, 1, &mut |_: &[f32], _: &[RowOf]| vec![0.0; 5]).unwrap_err();
        assert!(err.contains("5 action values for 3 observations"), "{err}");
        let err = expert_rollouts(kind, Variant::Source, 3, 0.0, 1, &mut |obs: &[f32], _: &[RowOf]| {
            vec![f32::NAN; obs.len() / kind.info().obs_dim * 4]
        })
        .unwrap_err();
        assert!(err.contains("NaN"), "{err}");
    }

    #[test]
    fn coloured_noise_is_smooth_and_has_the_set_spread() {
        let mut noise = ColouredNoise::new(3, 0.2);
        let samples: Vec<[f32; 3]> = (0..20_000).map(|_| noise.sample()).collect();
        let std = (samples.iter().map(|s| s[0] * s[0]).sum::<f32>() / samples.len() as f32).sqrt();
        let step = (samples.windows(2).map(|w| (w[1][0] - w[0][0]).powi(2)).sum::<f32>() / samples.len() as f32).sqrt();
        assert!((std - 0.2).abs() < 0.02, "{std}");
        assert!(step < 0.5 * std, "consecutive samples should be close: {step} vs {std}");
    }
}
