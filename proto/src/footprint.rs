//! What a run takes of the machine that serves it, estimated from its config alone: the
//! learner's memory, the run's shared memory and its disk. A coordinator admits a run
//! only where the estimate fits beside the runs already running.

use crate::config::RunConfig;
use crate::services::RolloutLimits;

/// A run's estimated use of its server, in bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Footprint {
    /// The learner's memory: [`LEARNER_BASE_BYTES`], [`EPOCH_COPIES`] copies of an
    /// epoch's steps, and the replay buffer of an off-policy algorithm.
    pub memory: u64,
    /// The rollout service's shared memory: every publisher's samples a subscriber buffer
    /// deep, each the size of a whole segment (rounded to a power of two, as allocated).
    pub shm: u64,
    /// The run folder: the checkpoints it keeps and the one being written (the networks, and
    /// the replay buffer twice over, as consecutive checkpoints share its unchanged
    /// blocks), and every epoch's rows.
    pub disk: u64,
}

/// The learner's memory beside its epoch data: burn, the networks and their optimizers,
/// the threads (measured at 30–60 MiB for the main job's learner; four times that).
pub const LEARNER_BASE_BYTES: u64 = 256 << 20;
/// Copies of an epoch's data a learner holds at once: the segments received, the batch
/// built from them, and the update's tensors with their gradients.
pub const EPOCH_COPIES: u64 = 4;
/// Auxiliary floats a step may carry, at most (a skill-based step's latent, decoded action
/// and three scalars are far fewer).
pub const AUX_FLOATS: u64 = 64;
/// A checkpoint's own files beside its networks, actor states and replay buffer: its
/// state, the episodes in progress and the manifest (a few KiB here; far more than that).
pub const CHECKPOINT_BASE_BYTES: u64 = 1 << 20;
/// Networks a learner keeps, at most (DSR's high-level policy and value, decoder, prior,
/// residual policy and value, RND target and predictor; a SAC's actor, critics and targets).
pub const NETWORKS: u64 = 8;
/// One epoch's row of metrics.csv and its TensorBoard events.
pub const EPOCH_ROW_BYTES: u64 = 8 << 10;

impl RunConfig {
    /// The bytes of the replay buffers of an off-policy algorithm (0 for the others): rows
    /// of s, a, r, done, s′, with up to [`AUX_FLOATS`] of latent or skill context, and a
    /// second buffer of the same size for an algorithm that also learns its low level.
    pub fn replay_bytes(&self) -> u64 {
        if !self.algo.reads("sac", "buffer_size") {
            return 0;
        }
        let task = self.task_info();
        let row = 4 * (2 * task.obs_dim as u64 + task.act_dim as u64 + AUX_FLOATS + 2);
        let buffers = if self.algo.reads("sac", "low_log_std") { 2 } else { 1 };
        self.sac.buffer_size.saturating_mul(row).saturating_mul(buffers)
    }

    /// The bytes of a checkpoint beside its replay buffer: [`CHECKPOINT_BASE_BYTES`], every
    /// actor's state at its longest, and [`NETWORKS`] two-hidden-layer MLPs as wide as the
    /// run's widest hidden layer from the observation and [`AUX_FLOATS`] to the action and
    /// [`AUX_FLOATS`], each with its weights and Adam's two moments in f32.
    pub fn checkpoint_bytes(&self) -> u64 {
        let task = self.task_info();
        let hidden = self.widest_hidden().max(1) as u64;
        let (inputs, outputs) = (task.obs_dim as u64 + AUX_FLOATS, task.act_dim as u64 + AUX_FLOATS);
        let params = inputs * hidden + hidden * hidden + hidden * outputs;
        let states = u64::from(self.fleet_limit()).saturating_mul(self.actor_state_shape().max_bytes() as u64);
        CHECKPOINT_BASE_BYTES.saturating_add(states).saturating_add(NETWORKS * 3 * 4 * params)
    }

    /// The run's [`Footprint`].
    pub fn footprint(&self) -> Footprint {
        let task = self.task_info();
        let step_floats = (task.obs_dim + task.act_dim + 2) as u64 + AUX_FLOATS;
        let replay = self.replay_bytes();
        let memory = LEARNER_BASE_BYTES
            .saturating_add(self.steps_per_epoch.saturating_mul(step_floats * 4).saturating_mul(EPOCH_COPIES))
            .saturating_add(replay);
        let segment = ((u64::from(self.segment_steps) * step_floats + task.obs_dim as u64) * 4 + 64).next_power_of_two();
        let segments_per_actor = self.steps_per_epoch as usize + 2 * self.envs_per_actor as usize + 1;
        let limits = RolloutLimits::for_run(self.fleet_limit() as usize, segments_per_actor);
        let shm = (limits.max_publishers as u64).saturating_mul(limits.subscriber_buffer as u64 + 4).saturating_mul(segment);
        // keep_checkpoints = 0 keeps every epoch's; one more is being written at a time.
        let kept = if self.keep_checkpoints == 0 { self.epochs } else { self.keep_checkpoints.min(self.epochs) };
        let checkpoints = u64::from(kept) + 1;
        let disk = checkpoints
            .saturating_mul(self.checkpoint_bytes())
            .saturating_add(replay.saturating_mul(2))
            .saturating_add(u64::from(self.epochs).saturating_mul(EPOCH_ROW_BYTES));
        Footprint { memory, shm, disk }
    }
}

impl Footprint {
    /// The sum of two footprints.
    pub fn plus(self, other: Self) -> Self {
        Self {
            memory: self.memory.saturating_add(other.memory),
            shm: self.shm.saturating_add(other.shm),
            disk: self.disk.saturating_add(other.disk),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Algo;

    /// The estimate against its definition, by hand for the main job's reach run.
    #[test]
    fn a_runs_footprint_is_its_epoch_copies_replay_segments_and_checkpoints() {
        let config = RunConfig {
            actors: 2,
            max_actors: 0,
            steps_per_epoch: 4096,
            segment_steps: 16,
            envs_per_actor: 8,
            epochs: 500,
            keep_checkpoints: 5,
            ..Default::default()
        };
        let task = config.task_info();
        let step = (task.obs_dim + task.act_dim + 2) as u64 + AUX_FLOATS;
        let footprint = config.footprint();
        assert_eq!(config.replay_bytes(), 0, "ppo keeps no replay");
        assert_eq!(footprint.memory, LEARNER_BASE_BYTES + 4096 * step * 4 * EPOCH_COPIES);
        // 2 actors + 4 spare publishers, a subscriber buffer of the epoch's segments at worst
        // (4096 + 2·8 + 1) and 8 more, 4 borrowed beside it, each a whole segment rounded up.
        let segment = ((16 * step + task.obs_dim as u64) * 4 + 64).next_power_of_two();
        assert_eq!(footprint.shm, 6 * (4096 + 17 + 8 + 4) * segment);
        let hidden = config.ppo.hidden as u64;
        let params = (task.obs_dim as u64 + AUX_FLOATS) * hidden + hidden * hidden + hidden * (task.act_dim as u64 + AUX_FLOATS);
        let checkpoint = CHECKPOINT_BASE_BYTES + 2 * config.actor_state_shape().max_bytes() as u64 + NETWORKS * 12 * params;
        assert_eq!(config.checkpoint_bytes(), checkpoint);
        assert_eq!(footprint.disk, 6 * checkpoint + 500 * EPOCH_ROW_BYTES);
        // Grows with what a spec can grow.
        let bigger = RunConfig { steps_per_epoch: 65_536, max_actors: 64, keep_checkpoints: 100, ..config.clone() };
        let big = bigger.footprint();
        assert_eq!(big.memory - LEARNER_BASE_BYTES, 16 * (footprint.memory - LEARNER_BASE_BYTES));
        assert!(big.shm > 10 * footprint.shm && big.disk > 10 * footprint.disk);
        let every = RunConfig { keep_checkpoints: 0, ..config.clone() }.footprint();
        assert_eq!(every.disk, 501 * checkpoint + 500 * EPOCH_ROW_BYTES, "keeping every checkpoint");
        // An off-policy run holds its replay in memory and (twice) on disk.
        let sac = RunConfig { algo: Algo::Sac, ..config };
        let replay = sac.sac.buffer_size * 4 * (2 * task.obs_dim as u64 + task.act_dim as u64 + AUX_FLOATS + 2);
        assert_eq!(sac.replay_bytes(), replay);
        assert_eq!(sac.footprint().memory, footprint.memory + replay);
        assert_eq!(sac.footprint().disk, 6 * sac.checkpoint_bytes() + 500 * EPOCH_ROW_BYTES + 2 * replay);
    }
}
