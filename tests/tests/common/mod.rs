//! Helpers of the end-to-end tests: a real coordinator on 127.0.0.1:0 launching real
//! processes of the `praxis-node` binary, and checks for what a run leaves behind.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use praxis_coordinator::Coordinator;
use praxis_proto::grpc::control_client::ControlClient;
use praxis_proto::grpc::{EpochMetrics, RunSpec, RunState, RunStatus, StartRunRequest, WatchRunRequest, run_event};
use tokio::net::TcpListener;
use tonic::transport::Channel;

/// The praxis CLI built by this package.
pub const PRAXIS: &str = env!("CARGO_BIN_EXE_praxis-node");

pub struct TestServer {
    pub addr: SocketAddr,
    pub runs_root: PathBuf,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl TestServer {
    /// Serves a fresh coordinator on 127.0.0.1:0 with its own runs folder.
    pub async fn start(name: &str) -> Self {
        let runs_root = std::env::temp_dir().join(format!("praxis-e2e-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs_root);
        std::fs::create_dir_all(&runs_root).unwrap();
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let coordinator = Coordinator::new(PathBuf::from(PRAXIS), runs_root.clone());
        let (shutdown, signal) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(async move {
            praxis_coordinator::serve(listener, coordinator, async {
                let _ = signal.await;
            })
            .await
            .unwrap();
        });
        Self { addr, runs_root, shutdown: Some(shutdown), task: Some(task) }
    }

    pub async fn client(&self) -> ControlClient<Channel> {
        for _ in 0..50 {
            if let Ok(client) = ControlClient::connect(format!("http://{}", self.addr)).await {
                return client;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        panic!("the coordinator at {} did not accept connections", self.addr);
    }

    pub async fn shutdown(mut self) {
        if let Some(shutdown) = self.shutdown.take() {
            let _ = shutdown.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap();
        }
        let _ = std::fs::remove_dir_all(&self.runs_root);
    }
}

/// A small reach spec with a unique run id.
pub fn reach_spec(run_id: &str, actors: u32, epochs: u32, steps_per_epoch: u64) -> RunSpec {
    RunSpec {
        task: "reach".into(),
        algo: "ppo".into(),
        actors,
        envs_per_actor: 8,
        epochs,
        steps_per_epoch,
        seed: 7,
        run_id: format!("{run_id}-{}", std::process::id()),
        ..Default::default()
    }
}

pub async fn start(client: &mut ControlClient<Channel>, spec: RunSpec) -> RunStatus {
    client.start_run(StartRunRequest { spec: Some(spec) }).await.expect("StartRun should accept the spec").into_inner()
}

/// Follows `WatchRun` to the end of the run, calling `on_epoch` for each epoch.
pub async fn watch_to_end(
    client: &mut ControlClient<Channel>,
    run_id: &str,
    mut on_epoch: impl FnMut(&EpochMetrics),
) -> (Vec<EpochMetrics>, RunStatus) {
    let mut stream = client.watch_run(WatchRunRequest { run_id: run_id.into() }).await.unwrap().into_inner();
    let mut epochs = Vec::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(600);
    loop {
        let message = tokio::time::timeout_at(deadline, stream.message()).await.expect("the run should end in time").unwrap();
        match message.and_then(|m| m.event) {
            Some(run_event::Event::Epoch(epoch)) => {
                on_epoch(&epoch);
                epochs.push(epoch);
            }
            Some(run_event::Event::State(status)) if status.state != RunState::Running as i32 => return (epochs, status),
            Some(_) => {}
            None => panic!("the watch stream ended before the run did"),
        }
    }
}

/// Every file under the iceoryx2 root and /dev/shm whose name mentions `run_id`.
pub fn files_mentioning(run_id: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(entry.path());
            } else if entry.file_name().to_string_lossy().contains(run_id) {
                found.push(entry.path());
            }
        }
    }
    found
}

/// Whether a process with `pid` exists (zombies included).
pub fn process_exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// After a run ended: none of its processes exists and none of its iceoryx2 files is left.
pub fn assert_nothing_left(status: &RunStatus) {
    for process in &status.processes {
        assert!(!process.alive, "{} {} should be reported dead: {status:?}", process.role, process.actor_id);
        assert!(!process_exists(process.pid), "{} {} (pid {}) is still there", process.role, process.actor_id, process.pid);
    }
    let files = files_mentioning(&status.run_id);
    assert!(files.is_empty(), "files of run {} are left: {files:?}", status.run_id);
}
