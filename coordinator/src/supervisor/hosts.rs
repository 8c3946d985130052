//! The host slots of a run's handle: admitting a host (or readmitting it under its name),
//! losing it, restarting and scaling its actors. Here, beside the record they change, so
//! the gRPC side (`crate::hosts`) goes through these methods and never the record.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use praxis_proto::grpc::{HostHello, RunState};
use praxis_proto::report::LearnerCommand;
use tokio::sync::watch;
use tonic::Status;
use tracing::warn;

use super::RunHandle;
use crate::host_slot::{HostSlot, MAX_HOST_SLOTS, Session};
use crate::relay::Relay;

/// Host connections so far, numbering each one's session.
static SESSIONS: AtomicU64 = AtomicU64::new(1);

impl RunHandle {
    pub(crate) fn running(&self) -> bool {
        let record = self.record.lock().expect("run record lock");
        record.state == RunState::Running && !record.stopping && !record.learner_finished
    }

    /// The host that runs `actor_id` now, if any.
    pub(crate) fn host_of(&self, actor_id: u32) -> Option<String> {
        let record = self.record.lock().expect("run record lock");
        record.hosts.iter().find(|h| h.actors.iter().any(|a| a.0 == actor_id)).map(|h| h.name.clone())
    }

    /// Admits `hello`'s host to the run (or readmits it under its name), and starts the
    /// relay with the first one.
    pub(crate) fn attach_host(&self, hello: &HostHello, address: String, who: &crate::host_slot::HostIdentity) -> Result<Session, Status> {
        if !self.running() {
            return Err(Status::failed_precondition(format!("run {}: not running", self.config.run_id)));
        }
        let relay = {
            let mut relay = self.relay.lock().expect("relay lock");
            match relay.as_ref() {
                Some(relay) if relay.alive() => relay.clone(),
                _ => {
                    if let Some(dead) = relay.take() {
                        warn!(run_id = self.config.run_id, "the host relay had stopped: starting it again");
                        dead.stop();
                    }
                    let started = Relay::start(&self.config).map_err(|e| Status::internal(format!("the host relay: {e}")))?;
                    *relay = Some(started.clone());
                    started
                }
            }
        };
        let mut record = self.record.lock().expect("run record lock");
        let limit = self.config.fleet_limit();
        // A host of this name not connected now is not in the wanted fleet.
        let others = record.wanted_fleet();
        if others + hello.actors > limit {
            return Err(Status::resource_exhausted(format!(
                "actors = {}: the run's fleet has {others} and max_actors = {limit} (a spec field) bounds it",
                hello.actors
            )));
        }
        let id = SESSIONS.fetch_add(1, Ordering::Relaxed);
        let index = match record.hosts.iter().position(|h| h.name == hello.name) {
            Some(index) if record.hosts[index].connected => {
                return Err(Status::already_exists(format!(
                    "name = {:?}: a host of that name is connected to run {} (from {})",
                    hello.name, self.config.run_id, record.hosts[index].address
                )));
            }
            // A lost host's slot goes back to the credential it joined with (or the admin).
            Some(index) if *who != crate::host_slot::HostIdentity::Admin && record.hosts[index].credential != *who => {
                return Err(Status::permission_denied(format!(
                    "name = {:?}: host {} of run {} joined with another credential",
                    hello.name, hello.name, self.config.run_id
                )));
            }
            Some(index) => index,
            None => {
                // Past MAX_HOST_SLOTS, the earliest-joined lost host's slot goes.
                if record.hosts.len() >= MAX_HOST_SLOTS {
                    let Some(oldest) = record.hosts.iter().position(|h| !h.connected) else {
                        return Err(Status::resource_exhausted(format!(
                            "run {}: {MAX_HOST_SLOTS} hosts are connected, the most a run keeps",
                            self.config.run_id
                        )));
                    };
                    record.hosts.remove(oldest);
                }
                let (assign, _) = watch::channel(Vec::new());
                record.hosts.push(HostSlot {
                    name: hello.name.clone(),
                    credential: who.clone(),
                    address: String::new(),
                    offered: 0,
                    target: 0,
                    connected: false,
                    session: 0,
                    connections: 0,
                    actors: Vec::new(),
                    assign,
                    counters: Arc::default(),
                    restarts: BTreeMap::new(),
                });
                record.hosts.len() - 1
            }
        };
        let host = &mut record.hosts[index];
        host.address = address;
        host.offered = hello.actors;
        host.target = hello.actors;
        host.connected = true;
        host.session = id;
        host.connections += 1;
        host.actors.clear();
        host.assign.send_replace(Vec::new());
        let room = Arc::new(tokio::sync::Semaphore::new(crate::relay::HOST_QUEUE_BYTES));
        Ok(Session { id, name: host.name.clone(), assign: host.assign.subscribe(), counters: host.counters.clone(), relay, room })
    }

    /// The host's connection `session` ended: its actors are gone for the epoch (the
    /// learner stops waiting for them), and its share goes to the others from the next
    /// epoch boundary.
    pub(crate) async fn detach_host(&self, name: &str, session: u64, reason: &str) {
        let ids: Vec<u32> = {
            let mut record = self.record.lock().expect("run record lock");
            let Some(host) = record.hosts.iter_mut().find(|h| h.name == name && h.session == session && h.connected) else { return };
            host.connected = false;
            host.assign.send_replace(Vec::new());
            std::mem::take(&mut host.actors).into_iter().map(|a| a.0).collect()
        };
        if self.running() {
            self.event(format!("host {name} lost ({reason}); its actors {ids:?} are gone for this epoch"));
        } else {
            self.event(format!("host {name} left: {reason}"));
        }
        for &actor_id in &ids {
            self.tell_learner(&LearnerCommand::ActorExited { actor_id, reason: format!("host {name} lost: {reason}") }).await;
            self.tell_learner(&LearnerCommand::ActorAbandoned { actor_id }).await;
        }
        if self.running() {
            self.request_fleet(format!("host {name} lost")).await;
        }
        self.broadcast_state();
    }

    /// Gives `actor_id` of its host a new incarnation (the host replaces the process) and
    /// tells the learner to wait for it again.
    pub(crate) async fn restart_host_actor(&self, actor_id: u32, exited: bool) {
        let restarted = {
            let mut record = self.record.lock().expect("run record lock");
            let incarnation = record.next_incarnation(actor_id);
            match record.hosts.iter_mut().find(|h| h.actors.iter().any(|a| a.0 == actor_id)) {
                Some(host) => {
                    for actor in host.actors.iter_mut().filter(|a| a.0 == actor_id) {
                        actor.1 = incarnation;
                    }
                    host.assign.send_replace(host.actors.clone());
                    Some((host.name.clone(), incarnation))
                }
                None => None,
            }
        };
        let Some((name, incarnation)) = restarted else { return };
        let how = if exited { "exited" } else { "stalled" };
        self.event(format!("actor {actor_id} of host {name} {how}: restarted there as incarnation {incarnation}"));
        self.tell_learner(&LearnerCommand::ActorStarted { actor_id, incarnation }).await;
    }

    /// A host reports that its process of `actor_id` (`incarnation`) ended.
    pub(crate) async fn host_actor_exited(&self, name: &str, actor_id: u32, incarnation: u32, exit: &str) {
        let current = {
            let record = self.record.lock().expect("run record lock");
            record.hosts.iter().any(|h| h.name == name && h.connected && h.actors.contains(&(actor_id, incarnation)))
        };
        if !current || !self.running() {
            return;
        }
        self.tell_learner(&LearnerCommand::ActorExited { actor_id, reason: format!("on host {name}: {exit}") }).await;
        // As for an own actor: a doubling backoff, and a cap on restarts in a row (a
        // process that lived RESTART_COUNT_RESET starts the count afresh).
        let restarts = {
            let mut record = self.record.lock().expect("run record lock");
            let Some(host) = record.hosts.iter_mut().find(|h| h.name == name) else { return };
            let entry = host.restarts.entry(actor_id).or_insert((0, Instant::now()));
            if entry.1.elapsed() >= crate::supervisor::RESTART_COUNT_RESET {
                entry.0 = 0;
            }
            entry.0
        };
        if restarts >= crate::supervisor::MAX_ACTOR_RESTARTS {
            self.event(format!("actor {actor_id} of host {name} not restarted: it crashed {} times", restarts + 1));
            self.tell_learner(&LearnerCommand::ActorAbandoned { actor_id }).await;
            return;
        }
        tokio::time::sleep(crate::supervisor::restart_backoff(restarts)).await;
        let still = {
            let mut record = self.record.lock().expect("run record lock");
            match record.hosts.iter_mut().find(|h| h.name == name && h.connected && h.actors.contains(&(actor_id, incarnation))) {
                Some(host) => {
                    host.restarts.insert(actor_id, (restarts + 1, Instant::now()));
                    true
                }
                None => false,
            }
        };
        if still && self.running() {
            self.restart_host_actor(actor_id, true).await;
        }
    }

    /// `ScaleActors` with `host`: that host's actor count from the next epoch boundary.
    pub async fn scale_host(&self, name: &str, actors: u32) -> Result<(), Status> {
        {
            let mut record = self.record.lock().expect("run record lock");
            let limit = self.config.fleet_limit();
            let before = record.wanted_fleet();
            let Some(host) = record.hosts.iter_mut().find(|h| h.name == name && h.connected) else {
                return Err(Status::not_found(format!("host = {name:?}: no host of that name is connected to run {}", self.config.run_id)));
            };
            if actors == 0 || actors > host.offered {
                return Err(Status::invalid_argument(format!("actors = {actors}: host {name} offered 1..={}", host.offered)));
            }
            let fleet = before - host.target + actors;
            if fleet > limit {
                return Err(Status::invalid_argument(format!("actors = {actors}: the fleet would be {fleet}, past max_actors = {limit}")));
            }
            host.target = actors;
        }
        self.request_fleet(format!("host {name} scaled to {actors} actors")).await;
        Ok(())
    }
}
