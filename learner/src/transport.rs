//! The learner's end of a run's iceoryx2 services: the rollout subscriber every actor
//! publishes segments and end-of-epoch markers to, and the weights publisher (history
//! depth 1) every actor reads its next policy from. The services are made by
//! `praxis_proto::services::create_run_services`, the one constructor the actors' side
//! opens too. [`Transport::collect`] gathers one epoch: it validates every frame and
//! keeps only the live fleet's frames of the epoch's version.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use praxis_proto::config::RunConfig;
use praxis_proto::frame::{self, Expect, Frame, MarkerPayload, Segment, SegmentHeader};
use praxis_proto::services;
use praxis_proto::weights::{self, WeightsHeader};
use tracing::warn;

use crate::error::TransportError;

/// What one epoch's collection produced.
#[derive(Default)]
pub struct Collected {
    pub segments: Vec<Segment>,
    pub markers: BTreeMap<u32, MarkerPayload>,
    /// The state each actor sent with its marker (`praxis_proto::actor_state`, unread
    /// here), for the epoch's checkpoint.
    pub states: BTreeMap<u32, Vec<u8>>,
    /// Seconds after the collection started at which each actor's marker arrived (from
    /// then on the actor waits for the next version).
    pub marker_s: BTreeMap<u32, f64>,
    pub env_steps: u64,
    pub segments_accepted: u64,
    pub rejected_stale: u64,
    pub rejected_malformed: u64,
    pub contributing: BTreeSet<u32>,
    /// The incarnation each marker came from.
    pub marker_incarnation: BTreeMap<u32, u64>,
    /// Actors reported stalled during the collection.
    pub stalled: BTreeSet<u32>,
    pub seconds: f64,
}

/// Whether `segment` fits its actor process's `cap` of env steps for the epoch (`taken`:
/// per (actor, incarnation), the steps taken so far), counting it if it does.
fn within_cap(taken: &mut BTreeMap<(u32, u64), u64>, segment: &Segment, cap: u64) -> bool {
    let incarnation = praxis_proto::ids::episode::incarnation(segment.episode_id);
    let steps = taken.entry((segment.actor_id, incarnation)).or_insert(0);
    if *steps + segment.steps() as u64 > cap {
        return false;
    }
    *steps += segment.steps() as u64;
    true
}

impl Collected {
    /// Takes `segment` into the epoch's batch, counting it.
    fn accept(&mut self, segment: Segment) {
        self.env_steps += segment.steps() as u64;
        self.segments_accepted += 1;
        self.contributing.insert(segment.actor_id);
        self.segments.push(segment);
    }

    /// Takes out what incarnations of `actor` older than `floor` sent (segments and the
    /// marker with its state), counting each frame stale; the counts stay consistent.
    pub fn drop_older(&mut self, actor: u32, floor: u64) {
        let old = |s: &Segment| s.actor_id == actor && praxis_proto::ids::episode::incarnation(s.episode_id) < floor;
        let (gone_steps, gone) =
            self.segments.iter().filter(|s| old(s)).fold((0u64, 0u64), |(steps, n), s| (steps + s.steps() as u64, n + 1));
        if gone > 0 {
            self.segments.retain(|s| !old(s));
            self.env_steps -= gone_steps;
            self.segments_accepted -= gone;
            self.rejected_stale += gone;
            if !self.segments.iter().any(|s| s.actor_id == actor) {
                self.contributing.remove(&actor);
            }
        }
        if self.marker_incarnation.get(&actor).is_some_and(|&i| i < floor) {
            self.markers.remove(&actor);
            self.states.remove(&actor);
            self.marker_s.remove(&actor);
            self.marker_incarnation.remove(&actor);
            self.rejected_stale += 1;
        }
    }
}

/// How long an epoch with no live actor waits for one being restarted (the coordinator's
/// backoff is at most 8 s) before it gives up.
const NO_FLEET_WAIT: Duration = Duration::from_secs(60);

/// How long [`Transport::collect`] waits on an actor that makes no progress: `steady`
/// after its last frame of the epoch, `first_frame` before its first (a process starting,
/// or an actor between versions); see `RunConfig::patience`.
#[derive(Debug, Clone, Copy)]
pub struct Patience {
    pub steady: Duration,
    pub first_frame: Duration,
}

/// Between two drains of the subscriber: what the epoch loop says.
pub enum Poll {
    /// Go on, counting frames of `live` (the live fleet); `restarting`: a dead actor of the
    /// fleet is being restarted (a fleet with no live actor waits for it); `floors`: (actor
    /// id, incarnation) of processes that now run those ids ([`Transport::raise_floor`]).
    Continue { live: BTreeSet<u32>, restarting: bool, floors: Vec<(u32, u64)> },
    /// Stop collecting: the run was asked to stop.
    Stop,
}

pub struct Transport {
    run_tag: u64,
    /// Per actor id, the newest incarnation seen in its segments' episode ids (an actor's
    /// episode ids start at `incarnation << 40`).
    incarnation_seen: BTreeMap<u32, u64>,
    /// Per actor id, the oldest incarnation whose segments still count: an actor reported
    /// stalled is killed, and nothing its process sent (had it resumed) may count.
    incarnation_floor: BTreeMap<u32, u64>,
    /// The env steps one actor process's segments may carry in an epoch: its quota and one
    /// segment per env ([`Transport::set_actor_step_cap`]); past it a segment is refused.
    actor_step_cap: u64,
    // Ports before services before the node: drop order is declaration order.
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], SegmentHeader>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], WeightsHeader>,
    _rollouts: services::Rollouts,
    _weights: services::Weights,
    _node: Node<ipc::Service>,
}

fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> TransportError {
    move |e| TransportError(format!("{what}: {e:?}"))
}

impl Transport {
    /// Creates the run's services (sized for its fleet limit) and the learner's ports;
    /// `blob_estimate` is the weight blob's expected size (the publisher grows past it).
    pub fn open(config: &RunConfig, blob_estimate: usize) -> Result<Self, TransportError> {
        let node = services::create_node(&config.run_id, &config.instance, Some(services::LEARNER_NODE)).map_err(TransportError)?;
        let (rollouts, weights_service, limits) = services::create_run_services(&node, config).map_err(TransportError)?;
        let subscriber =
            rollouts.subscriber_builder().buffer_size(limits.subscriber_buffer).create().map_err(ipc("create rollout subscriber"))?;
        let publisher = weights_service
            .publisher_builder()
            .initial_max_slice_len(blob_estimate)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ipc("create weights publisher"))?;
        Ok(Self {
            run_tag: praxis_proto::ids::run_tag(&config.run_id),
            incarnation_seen: BTreeMap::new(),
            incarnation_floor: BTreeMap::new(),
            actor_step_cap: u64::MAX,
            subscriber,
            publisher,
            _rollouts: rollouts,
            _weights: weights_service,
            _node: node,
        })
    }

    /// From now on only incarnation `incarnation` or newer of `actor` counts (a new process
    /// runs the id); what `collected` already holds of older ones is taken out again and
    /// counted stale, so an epoch never mixes two processes of one id.
    pub fn raise_floor(&mut self, actor: u32, incarnation: u64, collected: Option<&mut Collected>) {
        let floor = self.incarnation_floor.entry(actor).or_insert(0);
        *floor = (*floor).max(incarnation);
        if let Some(collected) = collected {
            collected.drop_older(actor, *floor);
        }
    }

    /// Publishes `blob` as version `policy_version` with `quota` steps per actor
    /// (`flags`: [`weights::FINAL`] when the run is over).
    pub fn publish(&mut self, policy_version: u64, quota: u64, flags: u16, blob: &[u8]) -> Result<(), TransportError> {
        let header = weights::weights_header(self.run_tag, policy_version, quota, flags, blob);
        let mut sample = self.publisher.loan_slice_uninit(blob.len()).map_err(ipc("loan weights sample"))?;
        *sample.user_header_mut() = header;
        sample.write_from_slice(blob).send().map_err(ipc("send weights"))?;
        Ok(())
    }

    /// The env steps one actor process may send in an epoch from now on: a segment past
    /// them is refused (counted as malformed), so no actor, own or a host's, makes the
    /// learner hold more than its share of an epoch.
    pub fn set_actor_step_cap(&mut self, cap: u64) {
        self.actor_step_cap = cap;
    }

    /// Receives frames until every actor of the live fleet has sent its marker for
    /// `policy_version`. `poll` runs after every drain of the subscriber (commands,
    /// stop requests) and gives the live fleet; `live` is the fleet at the start.
    ///
    /// Progress, not liveness: a live actor without its marker that sends nothing for
    /// longer than `patience` is declared stalled — `on_stall(actor, waited)` tells the
    /// epoch loop (which drops it from the fleet and reports it), and segments of that
    /// process's incarnation never count again. Returns `None` when `poll` stopped the
    /// collection.
    pub fn collect(
        &mut self,
        expect: &Expect,
        policy_version: u64,
        mut live: BTreeSet<u32>,
        patience: Patience,
        poll: &mut dyn FnMut() -> Poll,
        on_stall: &mut dyn FnMut(u32, Duration),
    ) -> Result<Option<Collected>, TransportError> {
        let started = Instant::now();
        let mut collected = Collected::default();
        let mut last_connection_update = Instant::now();
        // Per live actor: since when it is waited on, and whether it sent a frame yet.
        let mut progress: BTreeMap<u32, (Instant, bool)> = live.iter().map(|&a| (a, (started, false))).collect();
        let mut no_fleet_since: Option<Instant> = None;
        // Per (actor, incarnation): the env steps of its segments taken this epoch.
        let mut taken: BTreeMap<(u32, u64), u64> = BTreeMap::new();
        loop {
            let mut received = false;
            while let Some(sample) = self.subscriber.receive().map_err(ipc("receive segment"))? {
                received = true;
                match frame::decode(sample.user_header(), sample.payload(), expect) {
                    Err(e) => {
                        collected.rejected_malformed += 1;
                        warn!(error = %e, "dropping a malformed frame");
                    }
                    // Only the current fleet's segments of the current version count: an actor
                    // scaled away may still send a few before it stops.
                    Ok(Frame::Segment(segment))
                        if segment.policy_version == policy_version
                            && live.contains(&segment.actor_id)
                            && praxis_proto::ids::episode::incarnation(segment.episode_id)
                                >= self.incarnation_floor.get(&segment.actor_id).copied().unwrap_or(0) =>
                    {
                        if !within_cap(&mut taken, &segment, self.actor_step_cap) {
                            collected.rejected_malformed += 1;
                            warn!(actor = segment.actor_id, cap = self.actor_step_cap, "dropping a segment past its actor's steps");
                            continue;
                        }
                        let seen = self.incarnation_seen.entry(segment.actor_id).or_insert(0);
                        *seen = (*seen).max(praxis_proto::ids::episode::incarnation(segment.episode_id));
                        progress.insert(segment.actor_id, (Instant::now(), true));
                        collected.accept(segment);
                    }
                    Ok(Frame::EndOfEpoch { actor_id, incarnation, policy_version: v, marker, state })
                        if v == policy_version
                            && live.contains(&actor_id)
                            && incarnation >= self.incarnation_floor.get(&actor_id).copied().unwrap_or(0) =>
                    {
                        collected.marker_incarnation.insert(actor_id, incarnation);
                        collected.markers.insert(actor_id, marker);
                        collected.states.insert(actor_id, state);
                        collected.marker_s.entry(actor_id).or_insert_with(|| started.elapsed().as_secs_f64());
                    }
                    Ok(_) => collected.rejected_stale += 1,
                }
            }
            let restart_pending = match poll() {
                Poll::Stop => return Ok(None),
                Poll::Continue { live: fleet, restarting, floors } => {
                    for (actor, incarnation) in floors {
                        self.raise_floor(actor, incarnation, Some(&mut collected));
                    }
                    live = fleet;
                    restarting
                }
            };
            // Actors that joined (a restart) are waited on from now; gone ones not at all.
            let now = Instant::now();
            progress.retain(|a, _| live.contains(a));
            for &a in &live {
                progress.entry(a).or_insert((now, false));
            }
            let stalled: Vec<(u32, Duration)> = progress
                .iter()
                .filter(|(a, _)| !collected.markers.contains_key(a))
                .map(|(&a, &(since, heard))| (a, now - since, if heard { patience.steady } else { patience.first_frame }))
                .filter(|&(_, waited, limit)| waited > limit)
                .map(|(a, waited, _)| (a, waited))
                .collect();
            // An actor declared stalled now is killed and restarted by the coordinator: a
            // restart is pending even though this iteration's poll came before it.
            let stalled_now = !stalled.is_empty();
            for (actor, waited) in stalled {
                warn!(actor, waited_s = waited.as_secs_f64(), policy_version, "actor stalled: no progress; not counting it any more");
                // Its current process (the newest incarnation seen) is dead to the run from now
                // on; one that never sent a segment has nothing to ban (the kill stops it).
                let floor = self.incarnation_seen.get(&actor).map_or(0, |&seen| seen + 1);
                let entry = self.incarnation_floor.entry(actor).or_insert(0);
                *entry = (*entry).max(floor);
                progress.remove(&actor);
                live.remove(&actor);
                collected.stalled.insert(actor);
                on_stall(actor, waited);
            }
            // Every live actor has sent its marker — unless none is live and one is being
            // restarted (a one-actor fleet whose actor crashed), which the epoch waits for,
            // at most NO_FLEET_WAIT.
            let empty_since = *no_fleet_since.get_or_insert(now);
            if !live.is_empty() {
                no_fleet_since = None;
            }
            let wait_for_restart = live.is_empty() && (restart_pending || stalled_now) && empty_since.elapsed() < NO_FLEET_WAIT;
            if live.iter().all(|a| collected.markers.contains_key(a)) && !wait_for_restart {
                break;
            }
            if !received {
                // Late subscribers receive the history (the current weights) only when the
                // publisher updates its connections.
                if last_connection_update.elapsed() > Duration::from_millis(20) {
                    self.publisher.update_connections().map_err(ipc("update weight connections"))?;
                    last_connection_update = Instant::now();
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        collected.seconds = started.elapsed().as_secs_f64();
        Ok(Some(collected))
    }

    /// Keeps the weights' history reachable for late subscribers for `how_long` (at the
    /// end of a run, so actors read the final frame before the service goes).
    pub fn linger(&mut self, how_long: Duration) {
        let deadline = Instant::now() + how_long;
        while Instant::now() < deadline {
            let _ = self.publisher.update_connections();
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use praxis_proto::ids::episode;

    fn segment(actor_id: u32, incarnation: u32, steps: usize) -> Segment {
        Segment {
            policy_version: 4,
            actor_id,
            env_id: 0,
            episode_id: episode::id(incarnation, 7),
            segment_index: 0,
            flags: 0,
            obs: vec![0.0; steps],
            actions: vec![0.0; steps],
            log_probs: vec![0.0; steps],
            rewards: vec![0.0; steps],
            aux: Vec::new(),
            next_obs: vec![0.0],
        }
    }

    #[test]
    fn an_id_taken_over_keeps_only_the_new_process_frames_and_consistent_counts() {
        let mut collected = Collected::default();
        // Actor 1: two segments and the marker of incarnation 0, one segment of 3; actor 2: one.
        for s in [segment(1, 0, 4), segment(1, 0, 2), segment(1, 3, 5), segment(2, 0, 6)] {
            collected.env_steps += s.steps() as u64;
            collected.segments_accepted += 1;
            collected.contributing.insert(s.actor_id);
            collected.segments.push(s);
        }
        collected.markers.insert(1, MarkerPayload { env_steps: 6, segments: 2 });
        collected.states.insert(1, vec![1]);
        collected.marker_s.insert(1, 0.5);
        collected.marker_incarnation.insert(1, 0);
        collected.drop_older(1, 3);
        let kept: Vec<(u32, u64)> = collected.segments.iter().map(|s| (s.actor_id, episode::incarnation(s.episode_id))).collect();
        assert_eq!(kept, [(1, 3), (2, 0)]);
        assert_eq!((collected.env_steps, collected.segments_accepted, collected.rejected_stale), (11, 2, 3));
        assert!(collected.markers.is_empty() && collected.states.is_empty() && collected.marker_s.is_empty());
        assert_eq!(collected.contributing, BTreeSet::from([1, 2]));
        // The new process's own frames stay; an id with nothing left stops contributing.
        collected.drop_older(1, 3);
        assert_eq!(collected.segments.len(), 2);
        collected.drop_older(2, 1);
        assert_eq!(collected.contributing, BTreeSet::from([1]));
        assert_eq!(collected.env_steps, 5);
    }
}
