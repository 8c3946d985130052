//! Actor hosts on other machines (ARCHITECTURE.md §6, "Actor hosts as built").
//!
//! A host (`praxis host`) runs actor processes over iceoryx2 services of its own and keeps
//! one bidirectional gRPC stream (`praxis.v1.Hosts/Join`) to this coordinator. Here, on the
//! learner's machine, the run's [`Relay`](crate::relay::Relay) republishes the hosts' frames into the run's
//! rollout service — the learner's collection cannot tell them from its own actors' — and
//! hands every weight version the learner publishes to each host's stream once.
//!
//! The fleet the learner counts is `0..fleet`: the coordinator's own actors first, then
//! each connected host's, in join order ([`crate::host_slot::layout`]). A host that joins, is lost or is
//! scaled changes that fleet at the next epoch boundary (a `Scale` to the learner, which
//! re-splits the quota); a lost host's actors are reported gone at once, so the epoch in
//! progress completes without them. Version tags keep every epoch one weight version
//! whatever the path a frame took.

use std::collections::{BTreeMap, BTreeSet};
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use praxis_proto::frame::SegmentHeader;
use praxis_proto::grpc::hosts_server::Hosts;
use praxis_proto::grpc::{
    HostActor, HostAssign, HostCommand, HostHeartbeat, HostHello, HostMessage, HostRunEnded, HostWelcome, host_command, host_message,
};
use tokio::sync::mpsc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::warn;

use crate::host_slot::Session;
use crate::supervisor::RunHandle;

/// A host silent this long is lost (and a host treats a silent coordinator the same);
/// both sides send a heartbeat at a quarter of it.
pub const HOST_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a new stream may take to say hello.
const HELLO_TIMEOUT: Duration = Duration::from_secs(10);
/// The most actors one host may offer.
pub const MAX_HOST_ACTORS: u32 = 1024;
/// The most frames one batch may carry.
pub const MAX_BATCH_FRAMES: usize = 4096;
/// The largest message of a host stream either way (a Welcome carries the skills file).
pub const MAX_HOST_MESSAGE_BYTES: usize = 64 << 20;
/// The build every host must run: the same praxis as the coordinator.
pub const BUILD: &str = env!("CARGO_PKG_VERSION");

/// A host's name: `[a-z0-9-]`, 1 to 63 characters, not starting with '-' (a DNS label,
/// so a pod's name serves). `Err` says what the rule is.
pub fn validate_host_name(name: &str) -> Result<(), &'static str> {
    let ok = (1..=63).contains(&name.len())
        && name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        && !name.starts_with('-');
    if ok { Ok(()) } else { Err("[a-z0-9-], 1 to 63 characters, not starting with '-'") }
}

/// Why a host's hello is refused, naming the field and the value.
pub fn validate_hello(hello: &HostHello) -> Result<(), Status> {
    if let Err(rule) = validate_host_name(&hello.name) {
        return Err(Status::invalid_argument(format!("name = {:?}: {rule}", hello.name)));
    }
    if !(1..=MAX_HOST_ACTORS).contains(&hello.actors) {
        return Err(Status::invalid_argument(format!("actors = {}: must be in 1..={MAX_HOST_ACTORS}", hello.actors)));
    }
    if hello.build != BUILD {
        return Err(Status::failed_precondition(format!(
            "build = {:?}: this coordinator is praxis {BUILD:?}; run the same build on every host",
            hello.build
        )));
    }
    if hello.wire_version != u32::from(praxis_proto::WIRE_VERSION) {
        return Err(Status::failed_precondition(format!(
            "wire_version = {}: this coordinator's frames are version {}",
            hello.wire_version,
            praxis_proto::WIRE_VERSION
        )));
    }
    Ok(())
}

/// The run's config as a host gets it: the server's folders are not the host's business,
/// so the run folder and the skills file are named by placeholders (the host puts both in
/// its own work folder).
pub fn welcome_config(config: &praxis_proto::config::RunConfig) -> praxis_proto::config::RunConfig {
    let mut shared = config.clone();
    shared.run_dir = std::path::PathBuf::from(&config.run_id);
    if !shared.skills.as_os_str().is_empty() {
        shared.skills = std::path::PathBuf::from("skills.bin");
    }
    shared
}

/// The env steps one actor process may send under one weight version past its quota (the
/// weights' `quota_env_steps`): one segment per env, as a segment that began before the
/// quota was reached ends after it.
pub fn quota_slack(config: &praxis_proto::config::RunConfig) -> u64 {
    u64::from(config.envs_per_actor) * u64::from(config.segment_steps)
}

/// The weight version the run's hosts act in now (the newest the relay handed out) and
/// its per-actor quota; `None` before the first.
fn current_version(relay: &crate::relay::Relay) -> Option<(u64, u64)> {
    let latest = relay.weights.borrow().clone()?;
    let header = praxis_proto::weights::WeightsHeader::from_le_bytes(&latest.header).ok()?;
    Some((header.policy_version, header.quota_env_steps))
}

/// What a host's frames may still carry under the current weight version: per (actor,
/// incarnation), the env steps and markers relayed so far.
struct Budget {
    version: u64,
    sent: BTreeMap<(u32, u64), (u64, u32)>,
    /// [`quota_slack`] of the run.
    slack: u64,
}

/// Whether a host's frame is relayed (`Ok(true)`), passed over as no fault of the host's
/// (`Ok(false)`: of an earlier version, an earlier incarnation, or an actor taken from it
/// since), or dropped and counted (`Err`, why): it does not decode as the learner would
/// take it; names an actor, an incarnation or a version the run did not give the host;
/// or goes past its actor's quota for the version (one marker, and the quota's env steps
/// plus [`quota_slack`]).
fn judge_frame(
    header: &SegmentHeader,
    payload: &[u8],
    expect: &praxis_proto::frame::Expect,
    assigned: &BTreeMap<u32, u32>,
    retired: &BTreeSet<u32>,
    current: Option<(u64, u64)>,
    budget: &mut Budget,
) -> Result<bool, String> {
    use praxis_proto::frame::Frame;
    let frame = praxis_proto::frame::decode(header, payload, expect).map_err(|e| format!("malformed: {e}"))?;
    let Some(&incarnation) = assigned.get(&header.actor_id) else {
        if retired.contains(&header.actor_id) {
            return Ok(false);
        }
        return Err(format!("actor {} is not one of the host's", header.actor_id));
    };
    let (claimed, steps, marker) = match &frame {
        Frame::Segment(segment) => (praxis_proto::ids::episode::incarnation(segment.episode_id), u64::from(header.steps), 0),
        Frame::EndOfEpoch { incarnation, .. } => (*incarnation, 0, 1),
    };
    if claimed < u64::from(incarnation) {
        return Ok(false);
    }
    if claimed > u64::from(incarnation) {
        return Err(format!("actor {} claims incarnation {claimed}; the run assigned {incarnation}", header.actor_id));
    }
    let Some((version, quota)) = current else {
        return Err(format!("version {}: the run has handed out no weights yet", header.policy_version));
    };
    if header.policy_version < version {
        return Ok(false);
    }
    if header.policy_version > version {
        return Err(format!("version {}: the run's current version is {version}", header.policy_version));
    }
    if budget.version != version {
        (budget.version, budget.sent) = (version, BTreeMap::new());
    }
    let max_steps = quota + budget.slack;
    let sent = budget.sent.entry((header.actor_id, claimed)).or_insert((0, 0));
    if sent.0 + steps > max_steps || sent.1 + marker > 1 {
        return Err(format!(
            "actor {} went past its quota of {max_steps} env steps and one marker under version {version}",
            header.actor_id
        ));
    }
    *sent = (sent.0 + steps, sent.1 + marker);
    Ok(true)
}

/// Joins of a running run a coordinator takes in one second, over all hosts: past it a
/// Join is answered RESOURCE_EXHAUSTED, which a host retries after its backoff.
pub const MAX_JOINS_PER_SECOND: u32 = 32;

/// A host's batch judged frame by frame ([`judge_frame`]): the frames to relay, and why
/// each dropped one was (in order). A frame the learner would not take is dropped here,
/// before it reaches the relay's shared memory: no host can stop the relay, or make the
/// learner hold more than its actors' quota.
fn judge_batch(
    frames: Vec<praxis_proto::grpc::RelayedFrame>,
    expect: &praxis_proto::frame::Expect,
    assigned: &BTreeMap<u32, u32>,
    retired: &BTreeSet<u32>,
    current: Option<(u64, u64)>,
    budget: &mut Budget,
) -> (Vec<(SegmentHeader, Vec<u8>)>, Vec<String>) {
    let (mut relayed, mut drops) = (Vec::with_capacity(frames.len()), Vec::new());
    for frame in frames {
        let judged = SegmentHeader::from_le_bytes(&frame.header).map_err(|e| format!("malformed header: {e}")).and_then(|header| {
            judge_frame(&header, &frame.payload, expect, assigned, retired, current, budget).map(|relay| relay.then_some(header))
        });
        match judged {
            Ok(Some(header)) => relayed.push((header, frame.payload)),
            Ok(None) => {}
            Err(why) => drops.push(why),
        }
    }
    (relayed, drops)
}

/// The `praxis.v1.Hosts` service of a coordinator.
#[derive(Clone)]
pub struct HostService {
    coordinator: crate::Coordinator,
    /// The current second's start and the Joins taken in it.
    joins: Arc<std::sync::Mutex<(std::time::Instant, u32)>>,
}

impl HostService {
    pub fn new(coordinator: crate::Coordinator) -> Self {
        Self { coordinator, joins: Arc::new(std::sync::Mutex::new((std::time::Instant::now(), 0))) }
    }

    /// Takes one of the second's [`MAX_JOINS_PER_SECOND`] Joins.
    fn admit_join(&self) -> Result<(), Status> {
        let mut joins = self.joins.lock().expect("join counter lock");
        if joins.0.elapsed() >= Duration::from_secs(1) {
            *joins = (std::time::Instant::now(), 0);
        }
        if joins.1 >= MAX_JOINS_PER_SECOND {
            return Err(Status::resource_exhausted(format!("joins: {MAX_JOINS_PER_SECOND} a second at most; the host retries")));
        }
        joins.1 += 1;
        Ok(())
    }

    /// The run `run_id`, or the newest running one.
    fn pick_run(&self, run_id: &str) -> Result<Arc<RunHandle>, Status> {
        let runs = self.coordinator.runs();
        if !run_id.is_empty() {
            return runs.get(run_id).ok_or_else(|| Status::not_found(format!("run_id = {run_id:?}: no such run")));
        }
        runs.all()
            .into_iter()
            .filter(|run| run.running())
            .max_by_key(|run| run.started_at)
            .ok_or_else(|| Status::unavailable("no run is running: a host joins the newest running run (it retries)"))
    }
}

type CommandStream = Pin<Box<dyn Stream<Item = Result<HostCommand, Status>> + Send>>;

fn command(command: host_command::Command) -> HostCommand {
    HostCommand { command: Some(command) }
}

#[tonic::async_trait]
impl Hosts for HostService {
    type JoinStream = CommandStream;

    async fn join(&self, request: Request<Streaming<HostMessage>>) -> Result<Response<CommandStream>, Status> {
        let address = request.remote_addr().map_or_else(|| "unknown".to_string(), |a| a.to_string());
        let who = request.extensions().get::<crate::host_slot::HostIdentity>().cloned().unwrap_or(crate::host_slot::HostIdentity::Admin);
        let request_named = request.extensions().get::<crate::host_slot::NamedHosts>().cloned().unwrap_or_default();
        let mut inbound = request.into_inner();
        let hello = match tokio::time::timeout(HELLO_TIMEOUT, inbound.message()).await {
            Ok(Ok(Some(HostMessage { message: Some(host_message::Message::Hello(hello)) }))) => hello,
            Ok(Ok(_)) => return Err(Status::invalid_argument("message: a host's first message must be its hello")),
            Ok(Err(status)) => return Err(status),
            Err(_) => return Err(Status::deadline_exceeded(format!("no hello within {} s", HELLO_TIMEOUT.as_secs()))),
        };
        validate_hello(&hello)?;
        // A host credential joins under its own name only, so no host takes another's slot.
        if let crate::host_slot::HostIdentity::Named(bound) = &who
            && *bound != hello.name
        {
            return Err(Status::permission_denied(format!(
                "name = {:?}: this host's credential is bound to the name {bound:?}",
                hello.name
            )));
        }
        if let crate::host_slot::HostIdentity::Fleet(_) = &who
            && request_named.0.contains(&hello.name)
        {
            return Err(Status::permission_denied(format!(
                "name = {:?}: that host has a credential of its own; a fleet credential joins under another name",
                hello.name
            )));
        }
        let run = self.pick_run(&hello.run_id)?;
        self.admit_join()?;
        // The frames the learner will take, as it judges them (the shape may read the
        // skills file), and the skills file for the Welcome: once per run, off the runtime.
        let kit = run
            .joining
            .get_or_try_init(|| {
                let config = run.config.clone();
                async move {
                    tokio::task::spawn_blocking(move || crate::host_slot::JoinKit::of(&config))
                        .await
                        .map_err(|e| Status::internal(e.to_string()))?
                        .map(Arc::new)
                        .map_err(Status::internal)
                }
            })
            .await?
            .clone();
        let expect = kit.expect;
        let session = run.attach_host(&hello, address.clone(), &who).map_err(|status| {
            // The newest run ended between the pick and the attach: the host waits for the
            // next one. A host that named its run is told it is over.
            if status.code() == tonic::Code::FailedPrecondition && hello.run_id.is_empty() {
                Status::unavailable(status.message().to_string())
            } else {
                status
            }
        })?;
        run.event(format!("host {} joined from {address} with {} actors", hello.name, hello.actors));
        let welcome = HostWelcome {
            run_id: run.config.run_id.clone(),
            config_toml: welcome_config(&run.config).to_toml(),
            skills: kit.skills.clone(),
            host_timeout_ms: HOST_TIMEOUT.as_millis() as u32,
        };
        let (tx, rx) = mpsc::channel(16);
        tx.send(Ok(command(host_command::Command::Welcome(welcome)))).await.map_err(|_| Status::cancelled("the host went away"))?;
        run.request_fleet(format!("host {} joined", hello.name)).await;
        run.broadcast_state();
        tokio::spawn(async move {
            let reason = serve_host(&run, &session, &expect, inbound, &tx).await;
            run.detach_host(&hello.name, session.id, &reason).await;
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

/// Serves one host's stream until it ends; returns why.
async fn serve_host(
    run: &RunHandle,
    session: &Session,
    expect: &praxis_proto::frame::Expect,
    mut inbound: Streaming<HostMessage>,
    tx: &mpsc::Sender<Result<HostCommand, Status>>,
) -> String {
    let send =
        |c: host_command::Command| async move { matches!(tokio::time::timeout(HOST_TIMEOUT, tx.send(Ok(command(c)))).await, Ok(Ok(()))) };
    let mut assign = session.assign.clone();
    let mut weights = session.relay.weights.clone();
    weights.mark_changed();
    let mut ids: BTreeMap<u32, u32> = BTreeMap::new();
    // The ids the host held until its last assignment: its frames of them that were on the
    // stream when the assignment changed are not relayed, and are no fault of the host's.
    let mut retired: BTreeSet<u32> = BTreeSet::new();
    let mut heartbeat = tokio::time::interval(HOST_TIMEOUT / 4);
    let mut last_heard = tokio::time::Instant::now();
    let mut ending = run.ending.subscribe();
    let done = async move {
        let _ = ending.wait_for(|ended| *ended).await.is_ok();
    };
    tokio::pin!(done);
    let mut budget = Budget { version: 0, sent: BTreeMap::new(), slack: quota_slack(&run.config) };
    loop {
        tokio::select! {
            message = tokio::time::timeout_at(last_heard + HOST_TIMEOUT, inbound.message()) => {
                let message = match message {
                    Err(_) => return format!("no message for {} ms", HOST_TIMEOUT.as_millis()),
                    Ok(Err(status)) => return format!("its stream failed: {}", status.message()),
                    Ok(Ok(None)) => return "it closed its stream".to_string(),
                    Ok(Ok(Some(message))) => message,
                };
                last_heard = tokio::time::Instant::now();
                match message.message {
                    Some(host_message::Message::Frames(batch)) => {
                        if batch.frames.len() > MAX_BATCH_FRAMES {
                            return format!("frames: a batch of {} frames, more than {MAX_BATCH_FRAMES}", batch.frames.len());
                        }
                        // Judged on the blocking pool: a batch is up to 64 MiB of floats.
                        let current = current_version(&session.relay);
                        let (expect, ids_now, retired_now) = (*expect, ids.clone(), retired.clone());
                        let mut held = std::mem::replace(&mut budget, Budget { version: 0, sent: BTreeMap::new(), slack: 0 });
                        let judged = tokio::task::spawn_blocking(move || {
                            let judged = judge_batch(batch.frames, &expect, &ids_now, &retired_now, current, &mut held);
                            (judged, held)
                        })
                        .await;
                        let Ok(((relayed, drops), held)) = judged else { return "judging its frames failed".to_string() };
                        budget = held;
                        if let Some(why) = drops.last() {
                            if session.counters.dropped.fetch_add(drops.len() as u64, Ordering::Relaxed) == 0 {
                                warn!(run_id = run.config.run_id, host = session.name, why, "dropped a frame of the host (counted in its frames_dropped)");
                            }
                            *session.counters.last_drop.lock().expect("drop reason lock") = why.clone();
                        }
                        if !relayed.is_empty() {
                            // Room within this host's share, waited for no longer than a
                            // heartbeat: a relay that is behind slows this host's frames,
                            // never its stream or the other hosts'.
                            let bytes = relayed.iter().map(|(_, p)| p.len()).sum::<usize>();
                            match crate::relay::room_for(&session.relay.room, &session.room, bytes, HOST_TIMEOUT / 4).await {
                                Some(room) => {
                                    let frames = relayed.len() as u64;
                                    if session.relay.frames.send((room, relayed)).is_err() {
                                        return "the relay stopped".to_string();
                                    }
                                    session.counters.frames.fetch_add(frames, Ordering::Relaxed);
                                }
                                None => {
                                    let why = format!("the relay's queue is full (the learner is behind): a batch of {} frames dropped", relayed.len());
                                    session.counters.dropped.fetch_add(relayed.len() as u64, Ordering::Relaxed);
                                    *session.counters.last_drop.lock().expect("drop reason lock") = why;
                                }
                            }
                        }
                    }
                    Some(host_message::Message::ActorExited(exited)) => {
                        run.host_actor_exited(&session.name, exited.actor_id, exited.incarnation, &exited.exit).await;
                    }
                    Some(host_message::Message::Hello(_)) => return "message: a second hello".to_string(),
                    Some(host_message::Message::Heartbeat(_)) | None => {}
                }
            }
            Ok(()) = assign.changed() => {
                let actors = assign.borrow_and_update().clone();
                let assigned: BTreeMap<u32, u32> = actors.iter().copied().collect();
                retired = ids.keys().filter(|id| !assigned.contains_key(id)).copied().collect();
                ids = assigned;
                let actors = actors.into_iter().map(|(actor_id, incarnation)| HostActor { actor_id, incarnation }).collect();
                if !send(host_command::Command::Assign(HostAssign { actors })).await {
                    return "it did not take the assignment".to_string();
                }
            }
            Ok(()) = weights.changed() => {
                let latest = weights.borrow_and_update().clone();
                if let Some(latest) = latest {
                    if !send(host_command::Command::Weights((*latest).clone())).await {
                        return "it did not take the weights".to_string();
                    }
                    session.counters.weights.fetch_add(1, Ordering::Relaxed);
                }
            }
            _ = heartbeat.tick() => {
                if !send(host_command::Command::Heartbeat(HostHeartbeat {})).await {
                    return "it did not take a heartbeat".to_string();
                }
            }
            () = &mut done => {
                let _ = send(host_command::Command::RunEnded(HostRunEnded { reason: "the run ended".into() })).await;
                // The host closes its stream once its actors and services are gone.
                let _ = tokio::time::timeout(HOST_TIMEOUT, async { while let Ok(Some(_)) = inbound.message().await {} }).await;
                return "the run ended".to_string();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hello_is_refused_naming_the_field_and_the_value() {
        let good = HostHello {
            name: "host-a".into(),
            actors: 2,
            build: BUILD.into(),
            wire_version: u32::from(praxis_proto::WIRE_VERSION),
            run_id: String::new(),
        };
        assert!(validate_hello(&good).is_ok());
        let refused = |hello: HostHello| validate_hello(&hello).unwrap_err();
        let status = refused(HostHello { name: "Host_A".into(), ..good.clone() });
        assert!(status.message().contains("name = \"Host_A\""), "{status:?}");
        let status = refused(HostHello { actors: 0, ..good.clone() });
        assert!(status.message().contains("actors = 0"), "{status:?}");
        let status = refused(HostHello { build: "0.0.0-other".into(), ..good.clone() });
        assert_eq!(status.code(), tonic::Code::FailedPrecondition);
        assert!(status.message().contains("0.0.0-other") && status.message().contains(BUILD), "{status:?}");
        let status = refused(HostHello { wire_version: 999, ..good });
        assert!(status.message().contains("wire_version = 999"), "{status:?}");
    }

    #[test]
    fn a_welcome_names_none_of_the_servers_paths() {
        let config = praxis_proto::config::RunConfig {
            run_id: "reach-welcome".into(),
            run_dir: "/srv/praxis/runs/team/reach-welcome".into(),
            skills: "/srv/praxis/.praxis-cache/skills-0123.bin".into(),
            ..Default::default()
        };
        let text = welcome_config(&config).to_toml();
        assert!(!text.contains("/srv/praxis"), "{text}");
        assert!(text.contains("run_dir = \"reach-welcome\"") && text.contains("skills = \"skills.bin\""), "{text}");
        let without = welcome_config(&praxis_proto::config::RunConfig { skills: Default::default(), ..config });
        assert!(without.skills.as_os_str().is_empty());
    }
}
