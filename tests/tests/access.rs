//! Who may call what on a real `praxis serve`: a TLS server refuses plaintext, a host
//! credential joins only under its own name and calls nothing of the control API,
//! `--require-token` refuses to start without a token, a host that sends frames the
//! learner would not take cannot break the run, and `praxis host` writes through no
//! planted link.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use praxis_proto::grpc::control_client::ControlClient;
use praxis_proto::grpc::hosts_client::HostsClient;
use praxis_proto::grpc::{HostHello, HostMessage, ListRunsRequest, host_message};
use tonic::Code;
use tonic::metadata::MetadataValue;

const ADMIN: &str = "praxis-access-admin-0123456789";
const HOST: &str = "praxis-access-host-a-0123456789";
const FLEET_1: &str = "praxis-access-fleet-1-0123456789";
const FLEET_2: &str = "praxis-access-fleet-2-0123456789";

fn tls_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/tls").join(name)
}

/// A `praxis serve` on 127.0.0.1:0 with the admin token, host a's credential and `extra`
/// flags; stopped when dropped.
struct Served {
    child: std::process::Child,
    address: String,
    root: PathBuf,
}

impl Served {
    fn start(tag: &str, extra: &[&str]) -> Self {
        let root = std::env::temp_dir().join(format!("praxis-access-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let credentials = root.join("hosts");
        std::fs::write(&credentials, format!("# name token\nhost-a {HOST}\n* {FLEET_1}\n* {FLEET_2} # a second fleet\n")).unwrap();
        let mut child = Command::new(PRAXIS)
            .args(["serve", "--bind", "127.0.0.1:0", "--runs-root"])
            .arg(root.join("runs"))
            .arg("--host-credentials")
            .arg(&credentials)
            .args(extra)
            .env("PRAXIS_TOKEN", ADMIN)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let address = served_address(&mut child);
        Self { child, address, root }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// Sends `authorization: Bearer <token>`.
#[derive(Clone)]
struct Bearer(MetadataValue<tonic::metadata::Ascii>);

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        request.metadata_mut().insert("authorization", self.0.clone());
        Ok(request)
    }
}

fn bearer(token: &str) -> Bearer {
    Bearer(format!("Bearer {token}").parse().unwrap())
}

type Client = ControlClient<tonic::service::interceptor::InterceptedService<tonic::transport::Channel, Bearer>>;

async fn channel(address: &str, tls: bool) -> Result<tonic::transport::Channel, tonic::transport::Error> {
    let endpoint = if tls {
        let ca = tonic::transport::Certificate::from_pem(std::fs::read(tls_file("ca.pem")).unwrap());
        tonic::transport::Endpoint::from_shared(format!("https://{address}"))
            .unwrap()
            .tls_config(tonic::transport::ClientTlsConfig::new().ca_certificate(ca))?
    } else {
        tonic::transport::Endpoint::from_shared(format!("http://{address}")).unwrap()
    };
    endpoint.connect_timeout(Duration::from_secs(5)).timeout(Duration::from_secs(10)).connect().await
}

/// Opens a Join stream with `token` whose hello names `name`; the server's answer (the
/// stream is closed when it returns).
async fn join(address: &str, token: &str, name: &str) -> Result<(), tonic::Status> {
    let mut hosts = HostsClient::with_interceptor(channel(address, false).await.unwrap(), bearer(token));
    let hello = HostHello {
        name: name.into(),
        actors: 1,
        build: env!("CARGO_PKG_VERSION").into(),
        wire_version: u32::from(praxis_proto::WIRE_VERSION),
        run_id: String::new(),
    };
    let first = HostMessage { message: Some(host_message::Message::Hello(hello)) };
    // The stream stays open after the hello, as a host's does, until the answer came.
    let (sender, receiver) = tokio::sync::mpsc::channel(1);
    sender.send(first).await.unwrap();
    let answer = hosts.join(tokio_stream::wrappers::ReceiverStream::new(receiver)).await;
    drop(sender);
    answer.map(|_| ())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tls_server_refuses_a_plaintext_client_and_serves_one_that_verifies_it() {
    let cert = tls_file("server.pem").display().to_string();
    let key = tls_file("server.key").display().to_string();
    let server = Served::start("tls", &["--tls-cert", &cert, "--tls-key", &key]);
    // Plaintext HTTP/2 to a TLS port: the connection or its first call fails.
    let plaintext = match channel(&server.address, false).await {
        Ok(channel) => ControlClient::with_interceptor(channel, bearer(ADMIN)).list_runs(ListRunsRequest {}).await.map(|_| ()),
        Err(e) => Err(tonic::Status::unavailable(e.to_string())),
    };
    assert!(plaintext.is_err(), "a plaintext client was served by a TLS server");
    let mut client = ControlClient::with_interceptor(channel(&server.address, true).await.expect("TLS connects"), bearer(ADMIN));
    assert!(client.list_runs(ListRunsRequest {}).await.expect("TLS with the admin token is served").into_inner().runs.is_empty());
    // The CLI's client the same way: PRAXIS_TLS_CA names the CA.
    let output = Command::new(PRAXIS)
        .args(["status", "--server", &server.address])
        .env("PRAXIS_TOKEN", ADMIN)
        .env("PRAXIS_TLS_CA", tls_file("ca.pem"))
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "praxis status over TLS: {}", String::from_utf8_lossy(&output.stderr));
    assert_eq!(String::from_utf8_lossy(&output.stdout).trim(), "no runs");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_host_credential_joins_only_as_its_own_host_and_cannot_call_the_control_api() {
    let server = Served::start("hosts", &[]);
    let address = &server.address;
    // The control API: the admin token only.
    let mut as_host = ControlClient::with_interceptor(channel(address, false).await.unwrap(), bearer(HOST));
    let refused = as_host.list_runs(ListRunsRequest {}).await.unwrap_err();
    assert_eq!(refused.code(), Code::Unauthenticated, "{refused:?}");
    let start = as_host.start_run(praxis_proto::grpc::StartRunRequest::default()).await.unwrap_err();
    assert_eq!(start.code(), Code::Unauthenticated, "a host credential started a run: {start:?}");
    let mut as_admin = ControlClient::with_interceptor(channel(address, false).await.unwrap(), bearer(ADMIN));
    as_admin.list_runs(ListRunsRequest {}).await.expect("the admin token is served");
    // Hosts/Join: under another host's name refused; under its own it passes the check and
    // meets the run state (no run is running: UNAVAILABLE, which a host retries).
    let other = join(address, HOST, "host-b").await.unwrap_err();
    assert_eq!(other.code(), Code::PermissionDenied, "{other:?}");
    assert!(other.message().contains("bound to the name \"host-a\""), "{}", other.message());
    let own = join(address, HOST, "host-a").await.unwrap_err();
    assert_eq!(own.code(), Code::Unavailable, "{own:?}");
    // A fleet credential may not join under a name that has a credential of its own.
    let fleet = join(address, FLEET_1, "host-a").await.unwrap_err();
    assert_eq!(fleet.code(), Code::PermissionDenied, "{fleet:?}");
    assert!(fleet.message().contains("has a credential of its own"), "{}", fleet.message());
    let unknown = join(address, "praxis-access-nobody-0123456789", "host-a").await.unwrap_err();
    assert_eq!(unknown.code(), Code::Unauthenticated, "{unknown:?}");
}

#[test]
fn require_token_refuses_to_serve_without_one_and_host_credentials_need_an_admin_token() {
    let output = Command::new(PRAXIS)
        .args(["serve", "--bind", "127.0.0.1:0", "--require-token"])
        .env_remove("PRAXIS_TOKEN")
        .output_within(COMMAND_TIMEOUT);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("--require-token: no token"), "{}", String::from_utf8_lossy(&output.stderr));
    let root = std::env::temp_dir().join(format!("praxis-access-creds-{}", std::process::id()));
    std::fs::create_dir_all(&root).unwrap();
    let credentials = root.join("hosts");
    for (text, needle) in [
        (format!("host-a {HOST}\n"), "needs an admin token"),
        (format!("Host_A {HOST}\n"), "name \"Host_A\""),
        ("host-a short\n".to_string(), ":1: a bearer token must be at least 16"),
        (format!("host-a {ADMIN}\n"), "is the admin token"),
    ] {
        std::fs::write(&credentials, text).unwrap();
        let mut command = Command::new(PRAXIS);
        command.args(["serve", "--bind", "127.0.0.1:0", "--host-credentials"]).arg(&credentials);
        if needle == "needs an admin token" {
            command.env_remove("PRAXIS_TOKEN");
        } else {
            command.env("PRAXIS_TOKEN", ADMIN);
        }
        let output = command.output_within(COMMAND_TIMEOUT);
        assert!(!output.status.success(), "{needle}");
        assert!(String::from_utf8_lossy(&output.stderr).contains(needle), "{needle}: {}", String::from_utf8_lossy(&output.stderr));
    }
    std::fs::remove_dir_all(root).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_hosts_slot_is_taken_back_only_with_the_credential_it_joined_with() {
    let server = Served::start("slots", &[]);
    let address = server.address.clone();
    let mut admin = ControlClient::with_interceptor(channel(&address, false).await.unwrap(), bearer(ADMIN));
    let spec = praxis_proto::grpc::RunSpec { task: "reach".into(), actors: 1, epochs: 100_000, ..Default::default() };
    let run = admin.start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
    // Fleet credential 1 joins as host-x; the stream closes and the slot is lost.
    let mut joined = join(&address, FLEET_1, "host-x").await;
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while joined.as_ref().is_err_and(|e| e.code() == Code::Unavailable) && std::time::Instant::now() < deadline {
        joined = join(&address, FLEET_1, "host-x").await;
    }
    joined.expect("a fleet credential joins a running run");
    // Fleet credential 2 may not take host-x's slot: refused once the slot is lost (until
    // then it is still connected: ALREADY_EXISTS).
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let taken = loop {
        let answer = join(&address, FLEET_2, "host-x").await.unwrap_err();
        if answer.code() != Code::AlreadyExists || std::time::Instant::now() > deadline {
            break answer;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(taken.code(), Code::PermissionDenied, "{taken:?}");
    assert!(taken.message().contains("joined with another credential"), "{}", taken.message());
    // Its own credential takes it back.
    join(&address, FLEET_1, "host-x").await.expect("the credential host-x joined with rejoins it");
    admin.stop_run(praxis_proto::grpc::StopRunRequest { run_id: run.run_id }).await.unwrap();
}

/// A header of run `run_id`'s frame from `actor_id`, `steps` long, dimensions as given.
fn header(run_id: &str, actor_id: u32, steps: u32, obs_dim: u16) -> Vec<u8> {
    praxis_proto::frame::SegmentHeader {
        magic: praxis_proto::frame::SEGMENT_MAGIC,
        wire_version: praxis_proto::WIRE_VERSION,
        flags: 0,
        run_tag: praxis_proto::ids::run_tag(run_id),
        policy_version: 1,
        episode_id: 0,
        actor_id,
        env_id: 0,
        segment_index: 0,
        steps,
        obs_dim,
        act_dim: 4,
        aux_dim: 0,
        reserved: 0,
    }
    .to_le_bytes()
    .to_vec()
}

/// The payload of a one-step reach segment (12 observations, 4 actions, a log-probability,
/// a reward, the next observation) that is well formed but rewards 3e38.
fn poisoned_reward_payload() -> Vec<u8> {
    let mut floats = [0.0f32; 12 + 4 + 1 + 1 + 12];
    floats[16] = -1.0;
    floats[17] = 3e38;
    floats.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn host_named<'a>(status: &'a praxis_proto::grpc::RunStatus, name: &str) -> Option<&'a praxis_proto::grpc::HostStatus> {
    status.hosts.iter().find(|h| h.name == name)
}

/// A host that sends a malformed header, an oversized frame, a frame of another run and
/// one whose reward is out of the task's range is counted (frames_dropped) and the run goes
/// on (its weights stay finite, or the learner would fail it): a real host that joins afterwards has its
/// frames relayed and its actor counted in the epochs, where an oversized frame used to
/// end the relay for every later host.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_host_sending_malformed_or_oversized_frames_is_counted_and_the_run_goes_on() {
    use praxis_proto::grpc::{FrameBatch, HostHeartbeat, RelayedFrame, host_command};
    let server = Served::start("frames", &[]);
    let address = server.address.clone();
    let mut admin: Client = ControlClient::with_interceptor(channel(&address, false).await.unwrap(), bearer(ADMIN));
    let spec = praxis_proto::grpc::RunSpec { task: "reach".into(), actors: 1, epochs: 100_000, ..Default::default() };
    let run = admin.start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
    let run_id = run.run_id.clone();

    // The bad host: joins, keeps its stream alive, and waits for its actor id.
    let mut hosts = HostsClient::with_interceptor(channel(&address, false).await.unwrap(), bearer(ADMIN));
    let (sender, receiver) = tokio::sync::mpsc::channel(16);
    let hello = HostHello {
        name: "bad".into(),
        actors: 1,
        build: env!("CARGO_PKG_VERSION").into(),
        wire_version: u32::from(praxis_proto::WIRE_VERSION),
        run_id: run_id.clone(),
    };
    sender.send(HostMessage { message: Some(host_message::Message::Hello(hello)) }).await.unwrap();
    let mut commands =
        hosts.join(tokio_stream::wrappers::ReceiverStream::new(receiver)).await.expect("the bad host joins the running run").into_inner();
    let beat = sender.clone();
    let heartbeats = tokio::spawn(async move {
        while beat.send(HostMessage { message: Some(host_message::Message::Heartbeat(HostHeartbeat {})) }).await.is_ok() {
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    });
    let actor_id = tokio::time::timeout(Duration::from_secs(60), async {
        loop {
            match commands.message().await.unwrap().and_then(|c| c.command) {
                Some(host_command::Command::Assign(assign)) if !assign.actors.is_empty() => return assign.actors[0].actor_id,
                _ => {}
            }
        }
    })
    .await
    .expect("the bad host got an actor id");
    let frames = vec![
        RelayedFrame { header: vec![1, 2, 3], payload: Vec::new() },
        RelayedFrame { header: header(&run_id, actor_id, 5, 9), payload: vec![0; 8 << 20] },
        RelayedFrame { header: header("another-run", actor_id, 1, 9), payload: vec![0; 64] },
        // A well-formed reach segment of one step whose reward no task gives.
        RelayedFrame { header: header(&run_id, actor_id, 1, 12), payload: poisoned_reward_payload() },
    ];
    sender.send(HostMessage { message: Some(host_message::Message::Frames(FrameBatch { frames })) }).await.unwrap();
    let mut dropped = None;
    wait_until_async("the bad host's four frames counted as dropped", Duration::from_secs(30), async || {
        let status = admin.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
        dropped = host_named(&status, "bad").map(|h| (h.frames_dropped, h.last_drop.clone()));
        dropped.as_ref().is_some_and(|d| d.0 == 4)
    })
    .await;
    let (_, last) = dropped.unwrap();
    assert!(last.contains("malformed: reward at index 0 is 300000000000000000000000000000000000000, outside [0, 1]"), "{last}");
    heartbeats.abort();
    drop(sender);
    drop(commands);

    // A real host joins the same run; its frames reach the learner through the relay.
    let work = server.root.join("host-work");
    let mut real = Command::new(PRAXIS)
        .args(["host", "--coordinator", &address, "--actors", "1", "--name", "real", "--run", &run_id])
        .arg("--work-dir")
        .arg(&work)
        .env("PRAXIS_TOKEN", ADMIN)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut contributing = Vec::new();
    wait_until_async("an epoch the real host's actor contributed to", Duration::from_secs(120), async || {
        let status = admin.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
        let ids = host_named(&status, "real").map(|h| h.actor_ids.clone()).unwrap_or_default();
        contributing = status.last_epoch.map(|e| e.contributing_actors).unwrap_or_default();
        !ids.is_empty() && ids.iter().all(|id| contributing.contains(id))
    })
    .await;
    assert!(contributing.len() >= 2, "the run's own actor and the real host's: {contributing:?}");
    admin.stop_run(praxis_proto::grpc::StopRunRequest { run_id }).await.unwrap();
    let _ = real.kill();
    let _ = real.wait();
}

/// The learner and actors a server launches do not inherit its admin token: a process of
/// a run (which runs code paths fed by hosts and files) holds no credential of the API.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_runs_processes_do_not_inherit_the_admin_token() {
    let server = Served::start("environ", &[]);
    let mut admin: Client = ControlClient::with_interceptor(channel(&server.address, false).await.unwrap(), bearer(ADMIN));
    let spec = praxis_proto::grpc::RunSpec { task: "reach".into(), actors: 1, epochs: 100_000, ..Default::default() };
    let run = admin.start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
    assert_eq!(run.processes.len(), 2, "a learner and an actor: {:?}", run.processes);
    // The server itself has it (the test gave it), so the check can tell.
    let own = std::fs::read(format!("/proc/{}/environ", server.child.id())).unwrap();
    assert!(own.split(|b| *b == 0).any(|v| v.starts_with(b"PRAXIS_TOKEN=")));
    for process in &run.processes {
        let environ = std::fs::read(format!("/proc/{}/environ", process.pid)).unwrap();
        assert!(!environ.split(|b| *b == 0).any(|v| v.starts_with(b"PRAXIS_TOKEN=")), "{} {} has PRAXIS_TOKEN", process.role, process.pid);
    }
    admin.stop_run(praxis_proto::grpc::StopRunRequest { run_id: run.run_id }).await.unwrap();
}

/// `praxis serve` on loopback without a token says on stderr, before it serves, that every
/// user of the machine can control its runs; with a token it does not.
#[test]
fn a_tokenless_loopback_server_warns_that_every_local_user_can_control_it() {
    for (token, warns) in [(None, true), (Some(ADMIN), false)] {
        let root = std::env::temp_dir().join(format!("praxis-access-tokenless-{warns}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let mut command = Command::new(PRAXIS);
        command.args(["serve", "--bind", "127.0.0.1:0", "--runs-root"]).arg(&root).stdout(Stdio::piped()).stderr(Stdio::piped());
        command.env_remove("PRAXIS_TOKEN");
        if let Some(token) = token {
            command.env("PRAXIS_TOKEN", token);
        }
        let mut child = command.spawn().unwrap();
        // Its first stdout line comes after the warning.
        let _address = served_address(&mut child);
        child.kill().unwrap();
        let output = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(
            stderr.contains("serving without a token: every user of this machine can start, stop and read every run"),
            warns,
            "{stderr}"
        );
        let _ = std::fs::remove_dir_all(&root);
    }
}

/// `praxis host` never writes through a link planted where its folders go: a link planted
/// at the old fixed default `/tmp/praxis-host-NAME` is not used (a fresh owner-only folder
/// is), and a `--work-dir` that is a link, or whose `logs` is one, is refused naming it.
#[test]
fn praxis_host_never_writes_through_a_planted_symlink() {
    use std::os::unix::fs::PermissionsExt;
    let pid = std::process::id();
    let root = std::env::temp_dir().join(format!("praxis-access-planted-{pid}"));
    let _ = std::fs::remove_dir_all(&root);
    let victim = root.join("victim");
    std::fs::create_dir_all(&victim).unwrap();
    let host = |work: Option<&Path>, name: &str| {
        let mut command = Command::new(PRAXIS);
        // Nothing listens on port 1: the host would retry its connection for ever.
        command.args(["host", "--coordinator", "127.0.0.1:1", "--actors", "1", "--name", name]).env("RUST_LOG", "info");
        if let Some(work) = work {
            command.arg("--work-dir").arg(work);
        }
        command
    };
    // A refused folder ends the host at once; one that is not refused would leave it
    // retrying, which the deadline turns into a failure.
    let refused = |work: &Path| {
        let log = root.join("refused.log");
        let mut child = host(Some(work), "planted").stdout(Stdio::null()).stderr(std::fs::File::create(&log).unwrap()).spawn().unwrap();
        let mut status = None;
        wait_until("the host to exit", Duration::from_secs(30), || {
            status = child.try_wait().unwrap();
            status.is_some()
        });
        let stderr = std::fs::read_to_string(&log).unwrap();
        assert!(!status.unwrap().success(), "{stderr}");
        stderr
    };
    let link = root.join("work-link");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let stderr = refused(&link);
    assert!(stderr.contains("work-link: is a symbolic link"), "{stderr}");
    let work = root.join("work");
    std::fs::create_dir(&work).unwrap();
    std::os::unix::fs::symlink(&victim, work.join("logs")).unwrap();
    let stderr = refused(&work);
    assert!(stderr.contains("logs: is a symbolic link"), "{stderr}");

    let name = format!("planted-{pid}");
    let planted = std::env::temp_dir().join(format!("praxis-host-{name}"));
    let _ = std::fs::remove_file(&planted);
    std::os::unix::fs::symlink(&victim, &planted).unwrap();
    let log = root.join("default.log");
    let mut child = host(None, &name).stdout(Stdio::null()).stderr(std::fs::File::create(&log).unwrap()).spawn().unwrap();
    let mut used = None;
    wait_until("the host's start-up line naming its work folder", Duration::from_secs(30), || {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        used = text.split("work_dir=").nth(1).and_then(|rest| rest.split_whitespace().next()).map(PathBuf::from);
        used.is_some()
    });
    child.kill().unwrap();
    child.wait().unwrap();
    let used = used.unwrap();
    assert_ne!(used, planted, "the host used the planted link");
    let meta = std::fs::symlink_metadata(&used).unwrap();
    assert!(meta.is_dir() && meta.permissions().mode() & 0o777 == 0o700, "{used:?}: {meta:?}");
    assert!(used.join("logs").is_dir(), "{used:?} has no logs folder");
    let written: Vec<_> = std::fs::read_dir(&victim).unwrap().collect();
    assert!(written.is_empty(), "the host wrote through a link: {written:?}");
    std::fs::remove_file(&planted).unwrap();
    std::fs::remove_dir_all(&used).unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// Resident memory of process `pid` in bytes (VmRSS), 0 where it cannot be read.
fn rss_bytes(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .unwrap_or(0)
        * 1024
}

/// The version-bump flood: a host credential sends, for its one actor, batch after batch
/// of well-formed segments of the current weight version, interleaved with segments of a
/// version three ahead (which once reset the relay's count), and never its marker. Only its
/// quota for the version (plus a segment per env) reaches the learner, the rest is dropped
/// and counted, the learner's memory stays within a bound far below what was offered, and
/// the epoch completes without the silent actor.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_version_bump_flood_is_bounded_by_the_actors_quota_and_the_epoch_completes() {
    use praxis_proto::frame::{Segment, SegmentLayout, encode_segment};
    use praxis_proto::grpc::{FrameBatch, HostHeartbeat, RelayedFrame, host_command};
    let server = Served::start("flood", &[]);
    let address = server.address.clone();
    let mut admin: Client = ControlClient::with_interceptor(channel(&address, false).await.unwrap(), bearer(ADMIN));
    let spec =
        praxis_proto::grpc::RunSpec { task: "reach".into(), actors: 1, epochs: 100_000, actor_patience_s: 10.0, ..Default::default() };
    let run = admin.start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
    let run_id = run.run_id.clone();
    let mut hosts = HostsClient::with_interceptor(channel(&address, false).await.unwrap(), bearer(HOST));
    let (sender, receiver) = tokio::sync::mpsc::channel(4);
    let hello = HostHello {
        name: "host-a".into(),
        actors: 1,
        build: env!("CARGO_PKG_VERSION").into(),
        wire_version: u32::from(praxis_proto::WIRE_VERSION),
        run_id: run_id.clone(),
    };
    sender.send(HostMessage { message: Some(host_message::Message::Hello(hello)) }).await.unwrap();
    let mut commands = hosts.join(tokio_stream::wrappers::ReceiverStream::new(receiver)).await.expect("the host joins").into_inner();
    let beat = sender.clone();
    let heartbeats = tokio::spawn(async move {
        while beat.send(HostMessage { message: Some(host_message::Message::Heartbeat(HostHeartbeat {})) }).await.is_ok() {
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    });
    // The welcome's config, then an assignment and a weight version to flood under.
    let (mut config, mut assigned, mut weights) = (None, None, None);
    tokio::time::timeout(Duration::from_secs(60), async {
        while config.is_none() || assigned.is_none() || weights.is_none() {
            match commands.message().await.unwrap().and_then(|c| c.command) {
                Some(host_command::Command::Welcome(w)) => {
                    config = Some(praxis_proto::config::RunConfig::from_toml(&w.config_toml).unwrap())
                }
                Some(host_command::Command::Assign(a)) if !a.actors.is_empty() => {
                    assigned = Some((a.actors[0].actor_id, a.actors[0].incarnation))
                }
                Some(host_command::Command::Weights(w)) => {
                    weights = Some(praxis_proto::weights::WeightsHeader::from_le_bytes(&w.header).unwrap())
                }
                _ => {}
            }
        }
    })
    .await
    .expect("a welcome, an assignment and weights");
    let (config, (actor_id, incarnation), weights) = (config.unwrap(), assigned.unwrap(), weights.unwrap());
    let steps = config.segment_steps as usize;
    let layout = SegmentLayout { obs_dim: 12, act_dim: 4, aux_dim: 0 };
    let frame = |version: u64, index: u32| {
        let segment = Segment {
            policy_version: version,
            actor_id,
            env_id: index % config.envs_per_actor,
            episode_id: praxis_proto::ids::episode::id(incarnation, u64::from(index)),
            segment_index: 0,
            flags: 0,
            obs: vec![0.1; steps * 12],
            actions: vec![0.0; steps * 4],
            log_probs: vec![-1.0; steps],
            rewards: vec![0.0; steps],
            aux: Vec::new(),
            next_obs: vec![0.1; 12],
        };
        let mut payload = Vec::new();
        let header = encode_segment(&segment, praxis_proto::ids::run_tag(&run_id), layout, &mut payload);
        RelayedFrame { header: header.to_le_bytes().to_vec(), payload }
    };
    let learner = || {
        let run_dir = server.root.join("runs").join(&run_id);
        praxis_coordinator::cleanup::processes_naming(&run_dir)
            .into_iter()
            .find(|pid| std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| c.windows(7).any(|w| w == b"learner")))
    };
    let pid = learner().expect("the run's learner is running");
    let before = rss_bytes(pid);
    // 24 batches of 4096 segments, every tenth three versions ahead, each batch of the
    // newest version the host was sent (so at most the batches on their way when a version
    // ends pass as stale), within the 10 s the learner waits on the actor's progress.
    let batches = 24u64;
    let (mut latest, mut versions) = (weights, std::collections::BTreeSet::new());
    let frame_bytes = frame(latest.policy_version, 0).payload.len() as u64;
    for _ in 0..batches {
        while let Ok(command) = tokio::time::timeout(Duration::from_millis(1), commands.message()).await {
            if let Some(host_command::Command::Weights(w)) = command.unwrap().and_then(|c| c.command) {
                latest = praxis_proto::weights::WeightsHeader::from_le_bytes(&w.header).unwrap();
            }
        }
        versions.insert(latest.policy_version);
        let frames = (0..4096u32).map(|i| frame(latest.policy_version + if i % 10 == 9 { 3 } else { 0 }, i)).collect();
        sender.send(HostMessage { message: Some(host_message::Message::Frames(FrameBatch { frames })) }).await.unwrap();
    }
    // Frames are judged in order: once this malformed one is counted, the flood was judged.
    let last = vec![RelayedFrame { header: vec![0; 3], payload: Vec::new() }];
    sender.send(HostMessage { message: Some(host_message::Message::Frames(FrameBatch { frames: last })) }).await.unwrap();
    let offered = batches * 4096 * frame_bytes;
    let quota_frames = (weights.quota_env_steps + u64::from(config.envs_per_actor) * u64::from(config.segment_steps)) / steps as u64;
    let mut host = None;
    wait_until_async("the flood judged", Duration::from_secs(120), async || {
        let s = admin.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
        host = host_named(&s, "host-a").cloned();
        host.as_ref().is_some_and(|h| h.last_drop.starts_with("malformed header"))
    })
    .await;
    let host = host.unwrap();
    // At most the quota under each version the flood was sent under (a version that ends
    // mid-flood starts the next one's quota), and the rest dropped but for the few batches
    // on their way when a version ended, passed over as stale.
    let quotas = quota_frames * versions.len() as u64;
    assert!(host.frames_relayed <= quotas, "relayed {} frames, past {quotas} ({versions:?})", host.frames_relayed);
    let stale = 2 * 4096 * (versions.len() as u64);
    assert!(
        host.frames_dropped + host.frames_relayed + stale >= batches * 4096,
        "only {} of the flood's {} frames were dropped ({} relayed, versions {versions:?})",
        host.frames_dropped,
        batches * 4096,
        host.frames_relayed
    );
    // The epoch completes without the silent actor's marker.
    let epoch_now = async |admin: &mut Client| {
        admin.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner().epoch
    };
    let epoch = epoch_now(&mut admin).await;
    wait_until_async("the epoch's end", Duration::from_secs(120), async || epoch_now(&mut admin).await > epoch).await;
    let after = rss_bytes(pid);
    // What reached the learner is at most the quota's frames; far less than the flood.
    let bound = 24 << 20;
    eprintln!("the learner's RSS {before} -> {after} bytes under a flood of {offered} bytes, {} frames dropped", host.frames_dropped);
    assert!(
        after.saturating_sub(before) < bound,
        "the learner grew by {} bytes (from {before}) under a flood of {offered} bytes",
        after - before
    );
    assert!(offered > 4 * bound, "the flood ({offered} bytes) is large enough to tell");
    heartbeats.abort();
    admin.stop_run(praxis_proto::grpc::StopRunRequest { run_id }).await.unwrap();
}

/// The async runtime never waits on the disk: while 200 StartRun calls at once meet a runs
/// root of 100,000 files (100 MB) past its size cap, each measuring the store, every health
/// probe on another connection is answered SERVING within 1 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_answers_within_a_second_while_200_starts_meet_a_runs_root_of_100000_files() {
    use tonic_health::pb::{HealthCheckRequest, health_check_response::ServingStatus, health_client::HealthClient};
    let server = Served::start("load", &["--max-store-mb", "80", "--max-runs", "256", "--max-memory-mb", "0"]);
    let bulk = server.root.join("runs").join("bulk");
    for dir in 0..100 {
        let dir = bulk.join(format!("d{dir:03}"));
        std::fs::create_dir_all(&dir).unwrap();
        for file in 0..1000 {
            std::fs::write(dir.join(format!("f{file:04}")), [7u8; 1024]).unwrap();
        }
    }
    let admin: Client = ControlClient::with_interceptor(channel(&server.address, false).await.unwrap(), bearer(ADMIN));
    let starts: Vec<_> = (0..200)
        .map(|i| {
            let mut admin = admin.clone();
            tokio::spawn(async move {
                let spec = praxis_proto::grpc::RunSpec {
                    run_id: format!("hload-{i}"),
                    task: "reach".into(),
                    actors: 1,
                    epochs: 1,
                    ..Default::default()
                };
                admin.start_run(praxis_proto::grpc::StartRunRequest { spec: Some(spec) }).await
            })
        })
        .collect();
    let mut health = HealthClient::new(channel(&server.address, false).await.unwrap());
    let (mut probes, mut slowest) = (0, Duration::ZERO);
    while probes < 5 || !starts.iter().all(|s| s.is_finished()) {
        let asked = std::time::Instant::now();
        let answer = tokio::time::timeout(Duration::from_secs(5), health.check(HealthCheckRequest { service: "praxis.v1.Control".into() }))
            .await
            .expect("a health answer within 5 s")
            .expect("health answers");
        let took = asked.elapsed();
        slowest = slowest.max(took);
        assert_eq!(answer.into_inner().status, ServingStatus::Serving as i32, "probe {probes}");
        assert!(took < Duration::from_secs(1), "probe {probes} took {took:?}");
        probes += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut refused = 0;
    for start in starts {
        let answer = start.await.unwrap();
        let status = answer.expect_err("no run fits a store past its cap");
        assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
        assert!(status.message().starts_with(&format!("max_store_bytes = {}: the runs root ", 80 << 20)), "{}", status.message());
        refused += 1;
    }
    assert_eq!(refused, 200);
    eprintln!("{probes} health probes during 200 starts, the slowest {slowest:?}");
}
