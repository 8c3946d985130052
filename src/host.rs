//! `praxis host`: an actor host on another machine (ARCHITECTURE.md §6).
//!
//! It joins a coordinator over one bidirectional gRPC stream (`praxis.v1.Hosts/Join`),
//! creates the run's two iceoryx2 services under an instance of its own (so it shares
//! nothing with any other process of the run, even on one machine), runs the actor
//! processes the coordinator assigns, and relays: their segments and markers to the
//! coordinator in batches, and each weight version from it into the local weights service
//! (history 1, as the learner publishes it). Its iceoryx2 node is named as the learner's,
//! so the actors' check that their learner lives sees this stand-in.
//!
//! A lost connection (no message for the Welcome's timeout, or a broken stream) stops the
//! actors and the services; the host connects again with a backoff and rejoins at the
//! next epoch boundary with new incarnations. When a run ends it waits for the next one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use praxis_proto::config::RunConfig;
use praxis_proto::frame::SegmentHeader;
use praxis_proto::grpc::hosts_client::HostsClient;
use praxis_proto::grpc::{
    FrameBatch, HostActorExited, HostCommand, HostHeartbeat, HostHello, HostMessage, HostWelcome, RelayedFrame, host_command, host_message,
};
use praxis_proto::services;
use praxis_proto::weights::WeightsHeader;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tracing::{info, warn};

use crate::client::{ActorCount, TokenFromEnv};

/// Flags of `praxis host`.
#[derive(Debug, Args)]
pub struct HostArgs {
    /// The coordinator to join: `http://HOST:PORT` or `HOST:PORT`.
    #[arg(long)]
    pub coordinator: String,
    /// Actor processes: a number, or "auto" for one per available core.
    #[arg(long, default_value = "auto")]
    pub actors: ActorCount,
    /// This host's name ([a-z0-9-], at most 63) [default: the machine's host name].
    #[arg(long)]
    pub name: Option<String>,
    /// Where the host keeps each run's config, skills file and actor logs: a folder of
    /// this user's alone (made owner-only if missing) [default: a fresh one,
    /// /tmp/praxis-host-<name>-<8 hex>].
    #[arg(long)]
    pub work_dir: Option<PathBuf>,
    /// File holding the bearer token — the host's own credential, or the admin token
    /// [default: the `PRAXIS_TOKEN` variable].
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// The CA (PEM) of a TLS coordinator's certificate [default: the `PRAXIS_TLS_CA`
    /// variable; neither: plaintext].
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// The run to join [default: the newest running run].
    #[arg(long)]
    pub run: Option<String>,
    /// Exit after this many runs ended [default: 0, serve runs forever].
    #[arg(long, default_value_t = 0)]
    pub runs: u32,
}

/// Frames per batch on the stream, and bytes.
const BATCH_FRAMES: usize = 256;
const BATCH_BYTES: usize = 1 << 20;
/// Batches between the local relay thread and the stream: when full, the thread stops
/// draining the local subscriber and the actors' sends wait (bounded end to end).
const BATCH_QUEUE: usize = 8;
/// The most a message of the stream may be (a Welcome carries the skills file).
const MAX_MESSAGE_BYTES: usize = 64 << 20;
/// Reconnection backoff bounds.
const BACKOFF_MIN: Duration = Duration::from_millis(250);
const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// How one connection ended.
enum End {
    /// The run is over; the host may serve the next one.
    RunEnded,
    /// The connection was lost or refused for now; connect again.
    Lost(String),
}

fn host_name(args: &HostArgs) -> anyhow::Result<String> {
    let name = match &args.name {
        Some(name) => name.clone(),
        None => std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "host".into()).trim().to_lowercase(),
    };
    if let Err(rule) = praxis_coordinator::hosts::validate_host_name(&name) {
        bail!("--name {name:?}: {rule}");
    }
    Ok(name)
}

fn bearer(args: &HostArgs) -> anyhow::Result<Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>> {
    let token = match &args.token_file {
        Some(path) => Some(std::fs::read_to_string(path).with_context(|| format!("--token-file {}", path.display()))?.trim().to_string()),
        None => std::env::var("PRAXIS_TOKEN").ok().filter(|t| !t.is_empty()),
    };
    token.map(|t| format!("Bearer {t}").parse().context("the bearer token is not a valid header value")).transpose()
}

/// What a host authenticates with: its bearer token, and the CA of a TLS coordinator.
struct Auth {
    token: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>,
    tls_ca: Option<PathBuf>,
}

/// Whether a refusal will not change by trying again (a wrong token, build or request).
fn fatal(status: &tonic::Status) -> bool {
    matches!(
        status.code(),
        tonic::Code::Unauthenticated | tonic::Code::PermissionDenied | tonic::Code::InvalidArgument | tonic::Code::FailedPrecondition
    )
}

/// `praxis host`: serves runs until `--runs` ended (or forever), SIGTERM or Ctrl-C.
pub async fn run(args: HostArgs) -> anyhow::Result<()> {
    let name = host_name(&args)?;
    let actors = match args.actors {
        ActorCount::Count(n) => n,
        ActorCount::Auto => std::thread::available_parallelism().map_or(1, |n| n.get() as u32),
    };
    let auth = Auth { token: bearer(&args)?, tls_ca: args.tls_ca.clone().or_else(crate::client::tls_ca_from_env) };
    let work_dir = work_folder(args.work_dir.as_deref(), &name)?;
    private_subfolder(&work_dir.join("logs"))?;
    let exe = std::env::current_exe().context("locating the praxis executable")?;
    let hello = HostHello {
        name: name.clone(),
        actors,
        build: praxis_coordinator::hosts::BUILD.to_string(),
        wire_version: u32::from(praxis_proto::WIRE_VERSION),
        run_id: args.run.clone().unwrap_or_default(),
    };
    let mut terminate =
        tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).context("installing a SIGTERM handler")?;
    let stop = Arc::new(AtomicBool::new(false));
    let mut served = 0u32;
    let mut backoff = BACKOFF_MIN;
    let mut connection = 0u32;
    info!(name, actors, coordinator = args.coordinator, work_dir = %work_dir.display(), "actor host starting");
    loop {
        connection += 1;
        let session = serve(&args.coordinator, &hello, &auth, &work_dir, &exe, connection, &stop);
        let end = tokio::select! {
            end = session => end,
            _ = tokio::signal::ctrl_c() => { stop.store(true, Ordering::SeqCst); return Ok(()) }
            _ = terminate.recv() => { stop.store(true, Ordering::SeqCst); return Ok(()) }
        };
        match end {
            Ok(End::RunEnded) => {
                served += 1;
                backoff = BACKOFF_MIN;
                info!(name, served, "run ended");
                if args.runs > 0 && served >= args.runs {
                    return Ok(());
                }
            }
            Ok(End::Lost(reason)) => warn!(name, reason, "connection to the coordinator lost; connecting again"),
            Err(Refused::Fatal(status)) => bail!("the coordinator refused host {name}: {}", status.message()),
            Err(Refused::Retry(reason)) => info!(name, reason, "cannot join yet; trying again"),
        }
        tokio::time::sleep(backoff).await;
        backoff = (backoff * 2).min(BACKOFF_MAX);
    }
}

enum Refused {
    Fatal(tonic::Status),
    Retry(String),
}

fn refused(status: tonic::Status) -> Refused {
    if fatal(&status) { Refused::Fatal(status) } else { Refused::Retry(status.message().to_string()) }
}

/// One connection: join, serve the run's actors, until the run ends or the link is lost.
async fn serve(
    coordinator: &str,
    hello: &HostHello,
    auth: &Auth,
    work_dir: &Path,
    exe: &Path,
    connection: u32,
    stop: &Arc<AtomicBool>,
) -> Result<End, Refused> {
    let channel = crate::client::channel_endpoint(coordinator, auth.tls_ca.as_deref())
        .map_err(|e| Refused::Fatal(tonic::Status::invalid_argument(format!("--coordinator {coordinator:?}: {e:#}"))))?
        .connect_timeout(Duration::from_secs(3))
        .tcp_nodelay(true)
        .http2_keep_alive_interval(Duration::from_secs(1))
        .keep_alive_timeout(praxis_coordinator::hosts::HOST_TIMEOUT)
        .keep_alive_while_idle(true)
        .initial_stream_window_size(Some(4 << 20))
        .initial_connection_window_size(Some(16 << 20))
        .connect()
        .await
        .map_err(|e| Refused::Retry(format!("connecting to {coordinator}: {e}")))?;
    let mut client = HostsClient::with_interceptor(channel, TokenFromEnv(auth.token.clone()))
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let (out, out_rx) = mpsc::channel::<HostMessage>(32);
    out.send(HostMessage { message: Some(host_message::Message::Hello(hello.clone())) }).await.expect("the receiver is here");
    let mut inbound = client.join(ReceiverStream::new(out_rx)).await.map_err(refused)?.into_inner();
    let welcome = match tokio::time::timeout(Duration::from_secs(10), inbound.message()).await {
        Ok(Ok(Some(HostCommand { command: Some(host_command::Command::Welcome(welcome)) }))) => welcome,
        Ok(Ok(_)) => return Err(Refused::Retry("the coordinator's first message was not a welcome".into())),
        Ok(Err(status)) => return Err(refused(status)),
        Err(_) => return Err(Refused::Retry("no welcome within 10 s".into())),
    };
    let timeout = Duration::from_millis(u64::from(welcome.host_timeout_ms.clamp(500, 60_000)));
    let local = LocalRun::prepare(work_dir, &welcome, &hello.name, connection).map_err(|e| Refused::Retry(format!("{e:#}")))?;
    info!(run_id = local.config.run_id, dir = %local.config.run_dir.display(), "joined the run");
    let (batches_tx, mut batches) = mpsc::channel::<Vec<RelayedFrame>>(BATCH_QUEUE);
    let (weights_tx, weights_rx) = std::sync::mpsc::channel::<(WeightsHeader, Vec<u8>)>();
    let relay_stop = Arc::new(AtomicBool::new(false));
    let relay = {
        let (config, flag, global) = (local.config.clone(), relay_stop.clone(), stop.clone());
        std::thread::Builder::new()
            .name("host-local-relay".into())
            .spawn(move || local_relay(&config, &batches_tx, &weights_rx, &flag, &global))
            .map_err(|e| Refused::Retry(format!("spawning the relay thread: {e}")))?
    };
    let mut actors = Actors::new(exe, &local.config.run_dir, &work_dir.join("logs"), &local.config.instance);
    let end = session_loop(&mut inbound, &out, &mut batches, &weights_tx, &mut actors, hello.actors, timeout).await;
    actors.stop_all().await;
    relay_stop.store(true, Ordering::SeqCst);
    let relay_end =
        praxis_coordinator::cleanup::bounded("the local relay's end", praxis_coordinator::cleanup::CLEANUP_WAIT, move || relay.join());
    if let Some(Ok(Err(e))) = relay_end.await {
        warn!(error = %e, "the local relay failed");
    }
    // What the actors' processes left in shared memory goes too (dead nodes, then every
    // file of the connection's own instance: its relay and actors have all ended), and the
    // connection's folder (the actors' logs stay in the work dir's logs/).
    let (run_id, instance) = (local.config.run_id.clone(), local.config.instance.clone());
    praxis_coordinator::cleanup::bounded("the actors' shared-memory cleanup", praxis_coordinator::cleanup::CLEANUP_WAIT, move || {
        praxis_coordinator::cleanup::remove_ended_run_resources(&run_id, &instance)
    })
    .await;
    let _ = std::fs::remove_dir_all(&local.config.run_dir);
    Ok(end)
}

async fn session_loop(
    inbound: &mut tonic::Streaming<HostCommand>,
    out: &mpsc::Sender<HostMessage>,
    batches: &mut mpsc::Receiver<Vec<RelayedFrame>>,
    weights: &std::sync::mpsc::Sender<(WeightsHeader, Vec<u8>)>,
    actors: &mut Actors,
    offered: u32,
    timeout: Duration,
) -> End {
    let send = |message: host_message::Message| async move {
        matches!(tokio::time::timeout(timeout, out.send(HostMessage { message: Some(message) })).await, Ok(Ok(())))
    };
    let mut heartbeat = tokio::time::interval(timeout / 4);
    let mut last_heard = tokio::time::Instant::now();
    loop {
        tokio::select! {
            message = tokio::time::timeout_at(last_heard + timeout, inbound.message()) => {
                let command = match message {
                    Err(_) => return End::Lost(format!("no message from the coordinator for {} ms", timeout.as_millis())),
                    Ok(Err(status)) => return End::Lost(format!("the stream failed: {}", status.message())),
                    Ok(Ok(None)) => return End::Lost("the coordinator closed the stream".into()),
                    Ok(Ok(Some(command))) => command,
                };
                last_heard = tokio::time::Instant::now();
                match command.command {
                    Some(host_command::Command::Assign(assign)) => {
                        let wanted: Vec<(u32, u32)> = assign.actors.iter().map(|a| (a.actor_id, a.incarnation)).collect();
                        // Never more processes than offered, nor one id twice.
                        let ids: std::collections::BTreeSet<u32> = wanted.iter().map(|a| a.0).collect();
                        if wanted.len() > offered as usize || ids.len() != wanted.len() {
                            return End::Lost(format!("an assignment of {} actors ({} ids) for the {offered} offered", wanted.len(), ids.len()));
                        }
                        actors.reconcile(&wanted).await;
                    }
                    Some(host_command::Command::Weights(relayed)) => {
                        let header = match WeightsHeader::from_le_bytes(&relayed.header) {
                            Ok(header) => header,
                            Err(e) => return End::Lost(format!("weights from the coordinator: {e}")),
                        };
                        if weights.send((header, relayed.blob)).is_err() {
                            return End::Lost("the local relay stopped".into());
                        }
                    }
                    Some(host_command::Command::RunEnded(ended)) => {
                        info!(reason = ended.reason, "the coordinator ended the run");
                        return End::RunEnded;
                    }
                    Some(host_command::Command::Welcome(_)) => return End::Lost("a second welcome".into()),
                    Some(host_command::Command::Heartbeat(_)) | None => {}
                }
            }
            batch = batches.recv() => {
                let Some(frames) = batch else { return End::Lost("the local relay stopped".into()) };
                if !send(host_message::Message::Frames(FrameBatch { frames })).await {
                    return End::Lost("the coordinator did not take frames".into());
                }
            }
            Some((actor_id, incarnation, exit)) = actors.exits.recv() => {
                if actors.is_current(actor_id, incarnation) {
                    warn!(actor_id, incarnation, exit, "actor exited");
                    actors.forget(actor_id);
                    if !send(host_message::Message::ActorExited(HostActorExited { actor_id, incarnation, exit })).await {
                        return End::Lost("the coordinator did not take an exit".into());
                    }
                }
            }
            _ = heartbeat.tick() => {
                // Frames keep the coordinator informed too; a full queue already says so.
                let _ = out.try_send(HostMessage { message: Some(host_message::Message::Heartbeat(HostHeartbeat {})) });
            }
        }
    }
}

/// The run's files on this host.
struct LocalRun {
    config: RunConfig,
}

/// The host's work folder. `--work-dir` is made owner-only if it is missing, and must be a
/// folder only this user can change (no link planted in its place); the default is a fresh
/// folder in the temporary directory, created exclusively, so nothing another user planted
/// there beforehand is ever written through.
fn work_folder(given: Option<&Path>, name: &str) -> anyhow::Result<PathBuf> {
    use std::os::unix::fs::DirBuilderExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    if let Some(dir) = given {
        match std::fs::DirBuilder::new().mode(0o700).create(dir) {
            Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => bail!("--work-dir {}: {e}", dir.display()),
            _ => {}
        }
        services::check_private_folder(dir, uid).map_err(|why| anyhow::anyhow!("--work-dir {}: {why}", dir.display()))?;
        return Ok(dir.to_path_buf());
    }
    for _ in 0..16 {
        let dir = std::env::temp_dir().join(format!("praxis-host-{name}-{}", praxis_coordinator::process::random_instance()));
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => bail!("creating the work folder {}: {e}", dir.display()),
        }
    }
    bail!("no fresh work folder in {} after 16 tries: pass --work-dir", std::env::temp_dir().display())
}

/// `dir` inside the private work folder: created owner-only if missing, and refused if
/// it is anything but a folder of this user's (a link planted in its place among them).
fn private_subfolder(dir: &Path) -> anyhow::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => bail!("creating {}: {e}", dir.display()),
        _ => {}
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    services::check_private_folder(dir, unsafe { libc::geteuid() }).map_err(|why| anyhow::anyhow!("{}: {why}", dir.display()))
}

/// Writes `bytes` to `path`, owner-only, never through a link planted there.
fn write_private(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut file = praxis_coordinator::process::create_nofollow(path).with_context(|| format!("writing {}", path.display()))?;
    file.write_all(bytes).with_context(|| format!("writing {}", path.display()))
}

/// 8 hex digits of a hash of `text` (FNV-1a).
fn hex8(text: &str) -> String {
    let hash = text.bytes().fold(0x811c_9dc5u32, |h, b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193));
    format!("{hash:08x}")
}

impl LocalRun {
    /// Writes the run's config (its run_dir, instance and skills path made this host's)
    /// and skills file under `work_dir`.
    fn prepare(work_dir: &Path, welcome: &HostWelcome, name: &str, connection: u32) -> anyhow::Result<Self> {
        let mut config =
            RunConfig::from_toml(&welcome.config_toml).map_err(|e| anyhow::anyhow!("the run's config from the coordinator: {e}"))?;
        if config.run_id != welcome.run_id {
            bail!("the welcome's run_id {:?} differs from its config's {:?}", welcome.run_id, config.run_id);
        }
        // The services' names: the run's instance and 8 hex digits of this host and
        // connection, so a host never opens the learner's services, nor an earlier
        // connection's, even on one machine.
        let suffix = hex8(&format!("{name}/{connection}/{}", std::process::id()));
        config.instance = format!("{}{}", &config.instance[..config.instance.len().min(8)], suffix);
        let dir = work_dir.join(format!("{}-{}", config.run_id, config.instance));
        private_subfolder(&dir)?;
        private_subfolder(&work_dir.join("logs"))?;
        if !welcome.skills.is_empty() {
            let skills = dir.join("skills.bin");
            write_private(&skills, &welcome.skills)?;
            config.skills = skills;
        }
        config.run_dir = dir.clone();
        config.validate().map_err(|e| anyhow::anyhow!("the run's config on this host: {e}"))?;
        write_private(&dir.join("config.toml"), config.to_toml().as_bytes())?;
        Ok(Self { config })
    }
}

/// The host's side of the relay: the run's services under the host's instance, a
/// subscriber draining the actors' frames into batches for the stream, and a publisher of
/// the weights the stream brings.
fn local_relay(
    config: &RunConfig,
    batches: &mpsc::Sender<Vec<RelayedFrame>>,
    weights: &std::sync::mpsc::Receiver<(WeightsHeader, Vec<u8>)>,
    stop: &AtomicBool,
    global_stop: &AtomicBool,
) -> anyhow::Result<()> {
    let node = services::create_node(&config.run_id, &config.instance, Some(services::LEARNER_NODE)).map_err(anyhow::Error::msg)?;
    let (rollouts, weights_service, limits) = services::create_run_services(&node, config).map_err(anyhow::Error::msg)?;
    let subscriber = rollouts
        .subscriber_builder()
        .buffer_size(limits.subscriber_buffer)
        .create()
        .map_err(|e| anyhow::anyhow!("create the host's rollout subscriber: {e:?}"))?;
    let publisher = weights_service
        .publisher_builder()
        .initial_max_slice_len(256 << 10)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| anyhow::anyhow!("create the host's weights publisher: {e:?}"))?;
    let mut pending: Option<Vec<RelayedFrame>> = None;
    let mut last_update = Instant::now();
    while !stop.load(Ordering::SeqCst) && !global_stop.load(Ordering::SeqCst) {
        let mut busy = false;
        // A batch the stream could not take yet goes first; until it does, the local
        // subscriber is not drained (the actors' buffer is the bound).
        if let Some(batch) = pending.take() {
            match batches.try_send(batch) {
                Ok(()) => busy = true,
                Err(mpsc::error::TrySendError::Full(batch)) => pending = Some(batch),
                Err(mpsc::error::TrySendError::Closed(_)) => return Ok(()),
            }
        }
        if pending.is_none() {
            let mut batch = Vec::new();
            let mut bytes = 0;
            while batch.len() < BATCH_FRAMES && bytes < BATCH_BYTES {
                let Some(sample) = subscriber.receive().map_err(|e| anyhow::anyhow!("receive a frame: {e:?}"))? else { break };
                let header: &SegmentHeader = sample.user_header();
                bytes += sample.payload().len();
                batch.push(RelayedFrame { header: header.to_le_bytes().to_vec(), payload: sample.payload().to_vec() });
            }
            if !batch.is_empty() {
                busy = true;
                pending = Some(batch);
            }
        }
        while let Ok((header, blob)) = weights.try_recv() {
            busy = true;
            let mut sample = publisher.loan_slice_uninit(blob.len()).map_err(|e| anyhow::anyhow!("loan weights: {e:?}"))?;
            *sample.user_header_mut() = header;
            sample.write_from_slice(&blob).send().map_err(|e| anyhow::anyhow!("send weights: {e:?}"))?;
        }
        if !busy {
            // Late subscribers (an actor just started) get the history on an update.
            if last_update.elapsed() > Duration::from_millis(20) {
                publisher.update_connections().map_err(|e| anyhow::anyhow!("update weight connections: {e:?}"))?;
                last_update = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    Ok(())
}

/// The actor processes the coordinator assigned.
struct Actors {
    exe: PathBuf,
    run_dir: PathBuf,
    /// Where each actor's log goes, and the connection's instance that names them.
    logs: PathBuf,
    instance: String,
    /// Per actor id: the incarnation running, its pid and a pidfd of it (opened at spawn,
    /// so a signal never reaches a process that took the pid over).
    running: BTreeMap<u32, (u32, u32, Option<std::os::fd::OwnedFd>)>,
    exits_tx: mpsc::UnboundedSender<(u32, u32, String)>,
    exits: mpsc::UnboundedReceiver<(u32, u32, String)>,
    waits: Vec<tokio::task::JoinHandle<()>>,
}

impl Actors {
    fn new(exe: &Path, run_dir: &Path, logs: &Path, instance: &str) -> Self {
        let (exits_tx, exits) = mpsc::unbounded_channel();
        Self {
            exe: exe.to_path_buf(),
            run_dir: run_dir.to_path_buf(),
            logs: logs.to_path_buf(),
            instance: instance.to_string(),
            running: BTreeMap::new(),
            exits_tx,
            exits,
            waits: Vec::new(),
        }
    }

    fn is_current(&self, actor_id: u32, incarnation: u32) -> bool {
        self.running.get(&actor_id).is_some_and(|r| r.0 == incarnation)
    }

    fn forget(&mut self, actor_id: u32) {
        self.running.remove(&actor_id);
    }

    /// Runs exactly `wanted` (actor id, incarnation): stops the others, starts the missing.
    async fn reconcile(&mut self, wanted: &[(u32, u32)]) {
        let gone: Vec<u32> = self.running.iter().filter(|(id, (inc, ..))| !wanted.contains(&(**id, *inc))).map(|(id, _)| *id).collect();
        for id in gone {
            if let Some((_, pid, pidfd)) = self.running.remove(&id) {
                praxis_coordinator::process::signal_child(pid, pidfd.as_ref(), libc::SIGTERM);
            }
        }
        for &(actor_id, incarnation) in wanted {
            if self.is_current(actor_id, incarnation) {
                continue;
            }
            match self.spawn(actor_id, incarnation) {
                Ok((pid, pidfd)) => {
                    info!(actor_id, incarnation, pid, "actor started");
                    self.running.insert(actor_id, (incarnation, pid, pidfd));
                }
                Err(e) => {
                    warn!(actor_id, incarnation, error = %e, "actor not started");
                    let _ = self.exits_tx.send((actor_id, incarnation, format!("not started: {e}")));
                    self.running.insert(actor_id, (incarnation, 0, None));
                }
            }
        }
    }

    /// Starts the actor; its pid and a pidfd opened before its wait task can reap it.
    fn spawn(&mut self, actor_id: u32, incarnation: u32) -> std::io::Result<(u32, Option<std::os::fd::OwnedFd>)> {
        let log =
            praxis_coordinator::process::create_nofollow(&self.logs.join(format!("{}-actor-{actor_id}.{incarnation}.log", self.instance)))?;
        let mut command = tokio::process::Command::new(&self.exe);
        command
            .env_remove("PRAXIS_TOKEN")
            .arg("actor")
            .arg("--run-dir")
            .arg(&self.run_dir)
            .args(["--actor-id", &actor_id.to_string(), "--incarnation", &incarnation.to_string()])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::from(log))
            .kill_on_drop(true);
        // SAFETY: prctl and umask are async-signal-safe; an actor dies with its host.
        unsafe {
            command.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                libc::umask(0o077);
                Ok(())
            });
        }
        let mut child = command.spawn()?;
        let pid = child.id().unwrap_or(0);
        let pidfd = praxis_coordinator::process::open_pidfd(pid);
        let exits = self.exits_tx.clone();
        self.waits.push(tokio::spawn(async move {
            let status = child.wait().await;
            let clean = status.as_ref().is_ok_and(|s| s.success());
            if !clean {
                let _ = exits.send((actor_id, incarnation, praxis_coordinator::process::describe_exit(&status)));
            }
        }));
        Ok((pid, pidfd))
    }

    /// SIGTERM to every actor; what is left after 3 s is killed (its wait task owns the
    /// child, killed on drop).
    async fn stop_all(&mut self) {
        for (_, pid, pidfd) in std::mem::take(&mut self.running).into_values() {
            praxis_coordinator::process::signal_child(pid, pidfd.as_ref(), libc::SIGTERM);
        }
        let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
        for mut wait in self.waits.drain(..) {
            if tokio::time::timeout_at(deadline, &mut wait).await.is_err() {
                wait.abort();
                let _ = wait.await;
            }
        }
    }
}
