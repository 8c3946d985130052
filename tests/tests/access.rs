//! Who may call what on a real `praxis serve`: a TLS server refuses plaintext, a host
//! credential joins only under its own name and calls nothing of the control API,
//! `--require-token` refuses to start without a token, and a host that sends frames the
//! learner would not take cannot break the run.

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

fn host_named<'a>(status: &'a praxis_proto::grpc::RunStatus, name: &str) -> Option<&'a praxis_proto::grpc::HostStatus> {
    status.hosts.iter().find(|h| h.name == name)
}

/// A host that sends a malformed header, an oversized frame and a frame of another run is
/// counted (frames_dropped) and the run goes on: a real host that joins afterwards has its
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
    ];
    sender.send(HostMessage { message: Some(host_message::Message::Frames(FrameBatch { frames })) }).await.unwrap();
    let mut dropped = None;
    wait_until_async("the bad host's three frames counted as dropped", Duration::from_secs(30), async || {
        let status = admin.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
        dropped = host_named(&status, "bad").map(|h| (h.frames_dropped, h.last_drop.clone()));
        dropped.as_ref().is_some_and(|d| d.0 == 3)
    })
    .await;
    let (_, last) = dropped.unwrap();
    assert!(last.contains("malformed: run tag"), "{last}");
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
