//! rllab's snake (HiPPO's code: `vendor/mujoco_models/snake.xml` and
//! `sandbox/finetuning/envs/mujoco/snake_env.py` of rllab-finetuning), in rapier3d.
//!
//! Five capsules of length 1 and radius 0.1 (density 1000) in a chain along the head's
//! forward axis, joined by four hinges about z (±100°), each driven by a motor of torque
//! 50 · action. The snake lies in the plane: its root has two slides and a hinge, so it
//! translates in x, y and turns about z. It touches nothing (the XML's `predefined`
//! collision with no pairs) and moves through a viscous medium, density 4000 and viscosity
//! 0.1, by MuJoCo's inertia-box fluid forces ([`super::fluid_force`]).
//!
//! Generalised coordinates as MuJoCo's: qpos = (x, y, yaw, q₂…q₅), with (x, y) the root
//! frame's origin (1 behind the head link's centre), and qvel their rates.
//! Proprioception (12, the `ego_obs` HiPPO runs with): qpos[2..] (yaw unwrapped, 4 joint
//! angles), then qvel (ẋ, ẏ, yaw rate, 4 joint rates).
//!
//! One env step is 0.05 s (MuJoCo's 1 ms timestep × frame skip 50); rapier's implicit
//! joints need fewer substeps than MuJoCo's Euler (docs/tasks.md says how many and why).

use rapier3d::prelude::*;

use super::{QPOS_NOISE, QVEL_NOISE, Robot, RobotPhysics, fluid_force, inertia_box};
use crate::env::{ActionError, validate_action};
use praxis_policy::rng::Rng;

pub const LINKS: usize = 5;
pub const JOINTS: usize = LINKS - 1;
/// Capsule radius and cylinder length of every link.
pub const RADIUS: f32 = 0.1;
pub const LINK_LENGTH: f32 = 1.0;
const DENSITY: f32 = 1000.0;
/// Joint range, radians (±100°).
pub const JOINT_LIMIT: f32 = 100.0 * std::f32::consts::PI / 180.0;
/// Motor torque at |action| = 1 (ctrlrange ±50, gear 1).
pub const MAX_TORQUE: f32 = 50.0;
/// The medium (the XML's `<option density="4000" viscosity="0.1">`).
pub const MEDIUM_DENSITY: f64 = 4000.0;
pub const MEDIUM_VISCOSITY: f64 = 0.1;
/// Physics substeps per env step, each of one solver iteration (docs/tasks.md: a
/// serpentine's 20 s displacement at 10 × 1 lies within the spread of the finest
/// settings', at 0.42× the cost of rapier's default 4 iterations).
pub const SUBSTEPS: usize = 10;
/// rapier's solver iterations per substep (its default is 4).
pub const SOLVER_ITERATIONS: usize = 1;
/// Simulated seconds per env step (MuJoCo's 1 ms × frame skip 50).
pub const STEP_S: f32 = 0.05;
/// The hinges' damping, N·m·s/rad: the XML sets none.
pub const JOINT_DAMPING: f32 = 0.0;
/// An open-loop serpentine gait at env step `t`: a sine of 2 rad/s travelling from the
/// head to the tail, 1.5 rad a joint (the fastest of a 4 × 4 grid of frequencies and
/// phases, 2.5 m in 20 s; what `praxis render` and `praxis bench sim` drive the snake by).
pub fn serpentine(t: u32) -> [f32; JOINTS] {
    std::array::from_fn(|k| (0.1 * t as f32 - 1.5 * k as f32).sin())
}

/// The principal inertia of a capsule along x of cylinder length `h` and radius `r`
/// (axial first): a cylinder plus two hemispheres offset by the parallel-axis theorem.
pub fn capsule_inertia(density: f64, h: f64, r: f64) -> (f64, [f64; 3]) {
    let pi = std::f64::consts::PI;
    let m_cyl = density * pi * r * r * h;
    let m_sph = density * 4.0 / 3.0 * pi * r.powi(3);
    let axial = m_cyl * r * r / 2.0 + m_sph * 2.0 * r * r / 5.0;
    let perp = m_cyl * (r * r / 4.0 + h * h / 12.0) + m_sph * (2.0 * r * r / 5.0 + h * h / 4.0 + 3.0 * h * r / 8.0);
    (m_cyl + m_sph, [axial, perp, perp])
}

fn unit(yaw: f32) -> Vector {
    Vector::new(yaw.cos(), yaw.sin(), 0.0)
}

/// ẑ × v in the plane.
fn perp(v: Vector) -> Vector {
    Vector::new(-v.y, v.x, 0.0)
}

fn yaw_of(rotation: Rotation) -> f32 {
    let x = rotation * Vector::X;
    x.y.atan2(x.x)
}

fn wrap(angle: f32) -> f32 {
    let a = (angle + std::f32::consts::PI).rem_euclid(2.0 * std::f32::consts::PI) - std::f32::consts::PI;
    if a <= -std::f32::consts::PI { a + 2.0 * std::f32::consts::PI } else { a }
}

pub struct Snake {
    world: PhysicsWorld,
    /// Head first.
    links: [RigidBodyHandle; LINKS],
    /// Every link's equivalent inertia box (they are alike).
    /// Each link's equivalent inertia box (its fluid forces' shape).
    boxes: [[f64; 3]; LINKS],
    substeps: usize,
    /// The head's yaw, unwrapped (MuJoCo's unlimited root hinge accumulates).
    yaw: f32,
}

impl Snake {
    /// The snake at generalised position `qpos` and velocity `qvel` (MuJoCo's layout).
    pub fn at(physics: &RobotPhysics, qpos: [f32; 7], qvel: [f32; 7]) -> Self {
        let mut world = PhysicsWorld { gravity: Vector::ZERO, ..Default::default() };
        world.integration_parameters.dt = physics.step_s / physics.substeps as f32;
        world.integration_parameters.num_solver_iterations = SOLVER_ITERATIONS;
        let (mass, inertia) = capsule_inertia(f64::from(DENSITY), f64::from(LINK_LENGTH), f64::from(RADIUS));
        // Link k is the model file's body k (the head first): MuJoCo's body_mass and
        // body_inertia, each scaled on its own.
        let link_mass: [(f64, [f64; 3]); LINKS] = std::array::from_fn(|k| {
            let (m, i) = physics.body_scales(k);
            (mass * f64::from(m), inertia.map(|v| v * f64::from(i)))
        });
        // Forward kinematics: the root at (x, y) with the head's yaw; each joint 1 apart.
        let (origin, mut yaw) = (Vector::new(qpos[0], qpos[1], 0.0), qpos[2]);
        let (v_origin, mut omega) = (Vector::new(qvel[0], qvel[1], 0.0), qvel[2]);
        let head_centre = origin + unit(yaw) * LINK_LENGTH;
        let mut joint = origin + unit(yaw) * (LINK_LENGTH / 2.0);
        let mut v_joint = v_origin + perp(unit(yaw)) * (omega * LINK_LENGTH / 2.0);
        let mut poses = vec![(head_centre, yaw, v_origin + perp(unit(yaw)) * (omega * LINK_LENGTH), omega)];
        for k in 0..JOINTS {
            yaw += qpos[3 + k];
            omega += qvel[3 + k];
            let centre = joint - unit(yaw) * (LINK_LENGTH / 2.0);
            let v_centre = v_joint + perp(centre - joint) * omega;
            poses.push((centre, yaw, v_centre, omega));
            let next = joint - unit(yaw) * LINK_LENGTH;
            v_joint += perp(next - joint) * omega;
            joint = next;
        }
        let links: Vec<RigidBodyHandle> = poses
            .iter()
            .zip(&link_mass)
            .map(|(&(centre, yaw, v, w), &(mass, inertia))| {
                let mprops =
                    MassProperties::new(Vector::ZERO, mass as f32, Vector::new(inertia[0] as f32, inertia[1] as f32, inertia[2] as f32));
                // Not locked to the plane: rapier's locked axes upset its impulse joints (a
                // turning chain gains energy), and nothing here pushes out of the plane.
                world.insert_body(
                    RigidBodyBuilder::dynamic()
                        .translation(centre)
                        .rotation(Vector::Z * yaw)
                        .linvel(v)
                        .angvel(Vector::Z * w)
                        .additional_mass_properties(mprops)
                        .can_sleep(false),
                )
            })
            .collect();
        for &h in &links {
            // Bodies without colliders take their mass properties only when recomputed.
            world.bodies[h].recompute_mass_properties_from_colliders(&world.colliders);
        }
        for k in 0..JOINTS {
            let half = LINK_LENGTH / 2.0;
            let mut hinge = RevoluteJointBuilder::new(Vector::Z)
                .local_anchor1(Vector::new(-half, 0.0, 0.0))
                .local_anchor2(Vector::new(half, 0.0, 0.0))
                .limits([-JOINT_LIMIT, JOINT_LIMIT])
                .contacts_enabled(false);
            let damping = physics.damping_of(k, JOINT_DAMPING);
            if damping > 0.0 {
                hinge = hinge.motor_model(MotorModel::ForceBased).motor_velocity(0.0, damping);
            }
            world.insert_impulse_joint(links[k], links[k + 1], hinge);
        }
        Self {
            world,
            links: links.try_into().expect("five links"),
            boxes: link_mass.map(|(mass, inertia)| inertia_box(mass, inertia)),
            substeps: physics.substeps,
            yaw: qpos[2],
        }
    }

    /// How far the links have left the plane: the largest |z|, tilt (the rotation's x and
    /// y parts) and out-of-plane velocity of any link.
    pub fn off_plane(&self) -> f32 {
        self.links
            .iter()
            .map(|&h| {
                let b = &self.world.bodies[h];
                let (r, v, w) = (b.rotation(), b.linvel(), b.angvel());
                [b.translation().z, r.x, r.y, v.z, w.x, w.y].iter().fold(0.0f32, |m, x| m.max(x.abs()))
            })
            .fold(0.0, f32::max)
    }

    /// Each link's centre and yaw, head first (for rendering and tests).
    pub fn link_poses(&self) -> [(Vector, f32); LINKS] {
        self.links.map(|h| (self.world.bodies[h].translation(), yaw_of(*self.world.bodies[h].rotation())))
    }

    /// MuJoCo's qpos: the root origin, the head's unwrapped yaw and the joint angles.
    pub fn qpos(&self) -> [f32; 7] {
        let poses = self.link_poses();
        let origin = poses[0].0 - unit(poses[0].1) * LINK_LENGTH;
        let mut q = [origin.x, origin.y, self.yaw, 0.0, 0.0, 0.0, 0.0];
        for k in 0..JOINTS {
            q[3 + k] = wrap(poses[k + 1].1 - poses[k].1);
        }
        q
    }

    /// MuJoCo's qvel: the root origin's velocity, the head's yaw rate and the joint rates.
    pub fn qvel(&self) -> [f32; 7] {
        let head = &self.world.bodies[self.links[0]];
        let origin = head.translation() - unit(yaw_of(*head.rotation())) * LINK_LENGTH;
        let v = head.velocity_at_point(origin);
        let w: Vec<f32> = self.links.iter().map(|&h| self.world.bodies[h].angvel().z).collect();
        let mut q = [v.x, v.y, w[0], 0.0, 0.0, 0.0, 0.0];
        for k in 0..JOINTS {
            q[3 + k] = w[k + 1] - w[k];
        }
        q
    }

    /// One physics substep with the joints' motor torques `torques` (N·m).
    fn substep(&mut self, torques: &[f32; JOINTS]) {
        for (i, &h) in self.links.iter().enumerate() {
            let body = &mut self.world.bodies[h];
            body.reset_forces(false);
            body.reset_torques(false);
            // The link's principal frame is its own: the capsule lies along local x.
            let rotation = *body.rotation();
            let v = rotation.inverse() * body.linvel();
            let w = rotation.inverse() * body.angvel();
            let as64 = |v: Vector| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
            let (f, t) = fluid_force(self.boxes[i], MEDIUM_DENSITY, MEDIUM_VISCOSITY, as64(v), as64(w));
            let as32 = |a: [f64; 3]| Vector::new(a[0] as f32, a[1] as f32, a[2] as f32);
            let mut torque = rotation * as32(t);
            // Joint k's motor turns link k + 1 against link k.
            if i < JOINTS {
                torque.z -= torques[i];
            }
            if i > 0 {
                torque.z += torques[i - 1];
            }
            body.add_force(rotation * as32(f), false);
            body.add_torque(torque, false);
        }
        let before = yaw_of(*self.world.bodies[self.links[0]].rotation());
        self.world.step();
        self.yaw += wrap(yaw_of(*self.world.bodies[self.links[0]].rotation()) - before);
    }

    /// Solver iterations per substep from now on (for the substep measurement).
    pub fn set_solver_iterations(&mut self, iterations: usize) {
        self.world.integration_parameters.num_solver_iterations = iterations;
    }

    /// The links' total mass (kg), as the physics sees it.
    pub fn mass(&self) -> f64 {
        self.link_masses().iter().sum()
    }

    /// Each link's mass (kg), the head first, as the physics sees it.
    pub fn link_masses(&self) -> [f64; LINKS] {
        self.links.map(|h| f64::from(self.world.bodies[h].mass()))
    }

    /// Each link's equivalent inertia box (its fluid forces' shape), the head first.
    pub fn inertia_boxes(&self) -> [[f64; 3]; LINKS] {
        self.boxes
    }
}

impl Robot for Snake {
    const TASK: praxis_proto::registry::Task = praxis_proto::registry::Task::SnakeGather;
    const PROPRIO_DIM: usize = 12;
    const ACT_DIM: usize = JOINTS;
    const STEP_S: f32 = STEP_S;
    const SUBSTEPS: usize = SUBSTEPS;
    const JOINT_DAMPING: f32 = JOINT_DAMPING;
    const FRICTION: f32 = 0.0;

    fn build(physics: &RobotPhysics, rng: &mut Rng) -> Self {
        let qpos: [f32; 7] = std::array::from_fn(|_| (QPOS_NOISE * rng.normal()) as f32);
        let qvel: [f32; 7] = std::array::from_fn(|_| (QVEL_NOISE * rng.normal()) as f32);
        Self::at(physics, qpos, qvel)
    }

    fn initial(physics: &RobotPhysics) -> Self {
        Self::at(physics, [0.0; 7], [0.0; 7])
    }

    fn gait(t: u32) -> Vec<f32> {
        serpentine(t).to_vec()
    }

    /// 20 s of serpentine.
    const GAIT_STEPS: u32 = 400;

    fn step(&mut self, action: &[f32]) -> Result<(), ActionError> {
        validate_action(action, JOINTS)?;
        let torques: [f32; JOINTS] = std::array::from_fn(|k| action[k].clamp(-1.0, 1.0) * MAX_TORQUE);
        for _ in 0..self.substeps {
            self.substep(&torques);
        }
        super::check_finite(&self.world)
    }

    fn com_xy(&self) -> [f64; 2] {
        let masses = self.link_masses();
        if masses.iter().all(|&m| m == masses[0]) {
            // Links of one mass: the mean of their centres (the bits every run before
            // per-link masses had).
            let sum = self.links.iter().fold(Vector::ZERO, |acc, &h| acc + self.world.bodies[h].translation());
            let com = sum / LINKS as f32;
            return [f64::from(com.x), f64::from(com.y)];
        }
        let (mut sum, total) = ([0.0f64; 2], masses.iter().sum::<f64>());
        for (&h, m) in self.links.iter().zip(masses) {
            let c = self.world.bodies[h].translation();
            sum[0] += m * f64::from(c.x);
            sum[1] += m * f64::from(c.y);
        }
        [sum[0] / total, sum[1] / total]
    }

    fn heading(&self) -> f64 {
        f64::from(self.yaw)
    }

    fn top_view(&self) -> Vec<([f64; 2], [f64; 2], f64)> {
        let half = f64::from(LINK_LENGTH) / 2.0;
        let at = |c: Vector, yaw: f32, d: f64| [f64::from(c.x) + d * f64::from(yaw).cos(), f64::from(c.y) + d * f64::from(yaw).sin()];
        self.link_poses().iter().map(|&(c, yaw)| (at(c, yaw, -half), at(c, yaw, half), f64::from(RADIUS))).collect()
    }

    fn write_proprio(&self, out: &mut [f32]) {
        let (qpos, qvel) = (self.qpos(), self.qvel());
        out[..5].copy_from_slice(&qpos[2..]);
        out[5..12].copy_from_slice(&qvel);
    }
}
