//! The hosts of a run as the coordinator keeps them ([`HostSlot`]) and which actor ids each
//! connected host runs ([`layout`]): data that the supervisor's run record holds and the
//! host service updates.

use std::collections::BTreeMap;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use praxis_proto::grpc::HostStatus;
use tokio::sync::watch;

/// The credential a host's request came with. A host's slot in a run keeps the
/// credential it first joined with, and only that one (or the admin) may rejoin it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HostIdentity {
    /// The admin token, or no token set: any name.
    Admin,
    /// The credential of one host name.
    Named(String),
    /// A fleet credential (its line in the credentials, counted from 0): any name.
    Fleet(usize),
}

/// The host names that have a credential of their own (`NAME TOKEN` lines): a fleet
/// credential may not join under one, so it never takes a named host's slot.
#[derive(Clone, Debug, Default)]
pub struct NamedHosts(pub Arc<std::collections::BTreeSet<String>>);

/// One host of a run, as the coordinator keeps it.
#[derive(Debug)]
pub struct HostSlot {
    pub name: String,
    /// The credential the host first joined with: only it (or the admin) rejoins the slot.
    pub credential: HostIdentity,
    pub address: String,
    pub offered: u32,
    /// Actors of it the fleet should count (`ScaleActors` with `host`; at most `offered`).
    pub target: u32,
    pub connected: bool,
    /// Which connection of the host this is (a stale connection's end changes nothing).
    pub session: u64,
    pub connections: u32,
    /// What the host runs now: (actor id, incarnation).
    pub actors: Vec<(u32, u32)>,
    pub(crate) assign: watch::Sender<Vec<(u32, u32)>>,
    pub(crate) counters: Arc<Counters>,
    /// Per actor id: restarts after an exit in a row, and when the last one started.
    pub(crate) restarts: BTreeMap<u32, (u32, Instant)>,
}

/// What a host's streams carried, counted by its sessions.
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub(crate) frames: AtomicU64,
    pub(crate) weights: AtomicU64,
    pub(crate) dropped: AtomicU64,
    pub(crate) last_drop: std::sync::Mutex<String>,
}

impl HostSlot {
    pub fn status(&self, run_id: &str) -> HostStatus {
        HostStatus {
            name: self.name.clone(),
            address: self.address.clone(),
            run_id: run_id.to_string(),
            actors_offered: self.offered,
            actor_ids: self.actors.iter().map(|a| a.0).collect(),
            connected: self.connected,
            frames_relayed: self.counters.frames.load(Ordering::Relaxed),
            weights_sent: self.counters.weights.load(Ordering::Relaxed),
            connections: self.connections,
            frames_dropped: self.counters.dropped.load(Ordering::Relaxed),
            last_drop: self.counters.last_drop.lock().map(|s| s.clone()).unwrap_or_default(),
        }
    }
}

/// The actor ids of each host in a fleet of `fleet` whose own actors are `0..first`: the
/// connected hosts' `targets` in order, packed without gaps; a host that is not connected,
/// or does not fit whole, gets none.
pub fn layout(first: u32, fleet: u32, hosts: &[(bool, u32)]) -> Vec<Option<Range<u32>>> {
    let mut next = first;
    hosts
        .iter()
        .map(|&(connected, target)| {
            if !connected || target == 0 || next + target > fleet {
                return None;
            }
            let range = next..next + target;
            next += target;
            Some(range)
        })
        .collect()
}

/// The most host slots a run keeps (connected and lost); a new name past it takes the
/// slot of the earliest-joined host that is lost.
pub const MAX_HOST_SLOTS: usize = 256;

/// A host's own connection to its run: what the Hosts stream of one joined host holds.
pub(crate) struct Session {
    pub(crate) id: u64,
    /// The host's name (its hello's).
    pub(crate) name: String,
    pub(crate) assign: watch::Receiver<Vec<(u32, u32)>>,
    pub(crate) counters: Arc<Counters>,
    pub(crate) relay: Arc<crate::relay::Relay>,
    /// This connection's share of the relay's queue ([`crate::relay::HOST_QUEUE_BYTES`]).
    pub(crate) room: Arc<tokio::sync::Semaphore>,
}

/// What the learner of `config`'s run takes as a frame ([`praxis_proto::frame::decode`]).
fn expected_frames(config: &praxis_proto::config::RunConfig) -> Result<praxis_proto::frame::Expect, String> {
    let shape = praxis_policy::acting::RunShape::of(config)?;
    let task = config.task_info();
    let layout = praxis_proto::frame::SegmentLayout { obs_dim: task.obs_dim, act_dim: task.act_dim, aux_dim: shape.aux_dim() };
    Ok(praxis_proto::frame::Expect {
        run_tag: praxis_proto::ids::run_tag(&config.run_id),
        layout,
        bounds: config.frame_bounds(layout),
        max_steps: shape.segment_steps(),
        max_actors: config.fleet_limit(),
        max_state_bytes: config.actor_state_shape().max_bytes(),
    })
}

/// What every Join of a run sends and checks by: read once per run.
pub struct JoinKit {
    /// The frames the learner takes.
    pub expect: praxis_proto::frame::Expect,
    /// The run's skills file (empty for a run without one), for the Welcome.
    pub skills: Vec<u8>,
}

impl JoinKit {
    pub(crate) fn of(config: &praxis_proto::config::RunConfig) -> Result<Self, String> {
        let expect = expected_frames(config)?;
        let skills = if config.skills.as_os_str().is_empty() {
            Vec::new()
        } else {
            // Bounded and checked as the coordinator read it at the run's start.
            praxis_proto::skills::SkillsFile::read(&config.skills).map_err(|e| format!("the run's skills file: {e}"))?.into_bytes()
        };
        Ok(Self { expect, skills })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_get_consecutive_ids_after_the_own_actors_in_join_order() {
        let hosts = [(true, 2), (false, 3), (true, 1)];
        assert_eq!(layout(1, 4, &hosts), vec![Some(1..3), None, Some(3..4)]);
        // A fleet that is not yet grown (the scale is pending) leaves a later host out.
        assert_eq!(layout(1, 3, &hosts), vec![Some(1..3), None, None]);
        // A lost host's ids go to the next one.
        assert_eq!(layout(1, 2, &[(false, 2), (true, 1)]), vec![None, Some(1..2)]);
        assert_eq!(layout(0, 0, &[]), Vec::<Option<Range<u32>>>::new());
    }
}
