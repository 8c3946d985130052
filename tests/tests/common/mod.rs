//! Helpers of the end-to-end tests: a real coordinator on 127.0.0.1:0 launching real
//! processes of the `praxis-node` binary, and checks for what a run leaves behind.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use praxis_coordinator::Coordinator;
use praxis_proto::grpc::control_client::ControlClient;
use praxis_proto::grpc::{EpochMetrics, RunSpec, RunState, RunStatus, StartRunRequest, WatchRunRequest, run_event};
use tokio::net::TcpListener;
use tonic::transport::Channel;

/// The praxis CLI built by this package.
pub const PRAXIS: &str = env!("CARGO_BIN_EXE_praxis-node");

/// How long a test's gRPC call may take before it fails (the slowest, an Evaluate of a few
/// dozen episodes, takes seconds); for a stream, until its first answer.
pub const CALL_DEADLINE: Duration = Duration::from_secs(300);

pub struct TestServer {
    pub addr: SocketAddr,
    pub runs_root: PathBuf,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl TestServer {
    /// Serves a fresh coordinator on 127.0.0.1:0 with its own runs folder.
    pub async fn start(name: &str) -> Self {
        Self::start_with_limits(name, praxis_coordinator::Limits::default()).await
    }

    /// [`TestServer::start`] with other resource limits.
    pub async fn start_with_limits(name: &str, limits: praxis_coordinator::Limits) -> Self {
        let runs_root = std::env::temp_dir().join(format!("praxis-e2e-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs_root);
        std::fs::create_dir_all(&runs_root).unwrap();
        Self::start_in(runs_root, limits).await
    }

    /// A coordinator serving the runs under `runs_root` (an existing folder).
    #[allow(dead_code)]
    pub async fn start_in(runs_root: PathBuf, limits: praxis_coordinator::Limits) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let coordinator = Coordinator::with_limits(PathBuf::from(PRAXIS), runs_root.clone(), limits).with_skills_root(skills_root());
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

    /// A client whose every call fails after [`CALL_DEADLINE`] instead of hanging the test.
    pub async fn client(&self) -> ControlClient<Channel> {
        connect(&self.addr.to_string()).await
    }

    /// Stops the coordinator (its runs first); fails the test when that takes over a minute.
    pub async fn shutdown(mut self) {
        if let Some(shutdown) = self.shutdown.take() {
            let _ = shutdown.send(());
        }
        if let Some(task) = self.task.take() {
            tokio::time::timeout(Duration::from_secs(60), task)
                .await
                .expect("the coordinator should shut down within 60 s (its runs stopped, its calls ended)")
                .unwrap();
        }
        let _ = std::fs::remove_dir_all(&self.runs_root);
    }
}

/// Reads `praxis serve`'s first stdout line ("serving on ADDR") and returns ADDR; fails
/// the test with what it printed instead when the server exits first, and kills it when
/// no line comes within a minute.
pub fn served_address(child: &mut std::process::Child) -> String {
    use std::io::{BufRead, BufReader};
    let mut stdout = child.stdout.take().expect("praxis serve started with a piped stdout");
    let (sender, receiver) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let read = BufReader::new(&mut stdout).read_line(&mut line).map(|_| line);
        let _ = sender.send((read, stdout));
    });
    let Ok((read, stdout)) = receiver.recv_timeout(Duration::from_secs(60)) else {
        let _ = child.kill();
        let _ = child.wait();
        panic!("praxis serve printed no line within 60 s");
    };
    child.stdout = Some(stdout);
    let line = read.expect("reading praxis serve's stdout");
    line.trim().strip_prefix("serving on ").unwrap_or_else(|| panic!("praxis serve's first line is {line:?}")).to_string()
}

/// Starts the real `praxis serve` process on 127.0.0.1:0 with `runs` as its runs folder;
/// returns the child and the address it serves on.
pub fn serve_locally(runs: &Path) -> (std::process::Child, String) {
    serve_locally_with(runs, &[])
}

/// [`serve_locally`] with `env` set in the server's environment (a fault point's), and
/// the test binary's own fault points removed from it.
pub fn serve_locally_with(runs: &Path, env: &[(&str, &str)]) -> (std::process::Child, String) {
    let mut command = std::process::Command::new(PRAXIS);
    command.args(["serve", "--bind", "127.0.0.1:0", "--runs-root"]).arg(runs).stdout(std::process::Stdio::piped());
    command.env_remove("PRAXIS_FAULT_KILL_AFTER_CHECKPOINT_RENAME").envs(env.iter().copied());
    let mut child = command.spawn().expect("praxis serve starts");
    let address = served_address(&mut child);
    (child, address)
}

/// A client of the coordinator at `address` (host:port) whose every call fails after
/// [`CALL_DEADLINE`]; retried for 10 s while the server comes up.
pub async fn connect(address: &str) -> ControlClient<Channel> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let endpoint = tonic::transport::Endpoint::from_shared(format!("http://{address}")).unwrap().timeout(CALL_DEADLINE);
    loop {
        match endpoint.connect().await.map(ControlClient::new) {
            Ok(client) => return client,
            Err(e) if Instant::now() > deadline => panic!("the coordinator at {address} did not accept connections: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    }
}

/// [`wait_until`] for a condition that awaits (a gRPC call): polls it every 20 ms.
pub async fn wait_until_async(what: &str, timeout: Duration, mut condition: impl AsyncFnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !condition().await {
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Polls `condition` every 20 ms until it holds; fails the test, naming `what`, once
/// `timeout` has passed without it. The one way a test here waits for something.
pub fn wait_until(what: &str, timeout: Duration, mut condition: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !condition() {
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls `GetRun` until the run's status satisfies `condition` and returns that status;
/// fails the test, naming `what`, once `timeout` has passed without it.
pub async fn wait_for_status(
    client: &mut ControlClient<Channel>,
    run_id: &str,
    what: &str,
    timeout: Duration,
    condition: impl Fn(&RunStatus) -> bool,
) -> RunStatus {
    let deadline = Instant::now() + timeout;
    loop {
        let status = client.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.into() }).await.expect("GetRun").into_inner();
        if condition(&status) {
            return status;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}: {status:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// How long a test lets one CLI command run (the longest, `praxis pretrain` of the main
/// job's skills, takes about 4 minutes on a loaded 2-core machine).
pub const COMMAND_TIMEOUT: Duration = Duration::from_secs(900);

/// `Command::output` with a deadline: a command that hangs fails the test (and is killed)
/// instead of hanging it.
pub trait OutputWithin {
    fn output_within(&mut self, timeout: Duration) -> std::process::Output;
}

impl OutputWithin for std::process::Command {
    fn output_within(&mut self, timeout: Duration) -> std::process::Output {
        use std::io::Read;
        use std::process::Stdio;
        let mut child = self.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("the command should start");
        let read = |mut pipe: Box<dyn Read + Send>| {
            std::thread::spawn(move || {
                let mut bytes = Vec::new();
                let _ = pipe.read_to_end(&mut bytes);
                bytes
            })
        };
        let stdout = read(Box::new(child.stdout.take().unwrap()));
        let stderr = read(Box::new(child.stderr.take().unwrap()));
        let status = wait_child(&mut child, &format!("{self:?}"), timeout);
        std::process::Output { status, stdout: stdout.join().unwrap(), stderr: stderr.join().unwrap() }
    }
}

/// Waits for `child` to exit, polling; fails the test, naming `what`, after `timeout`
/// (and kills the child, so a hung process does not outlive the test).
pub fn wait_child(child: &mut std::process::Child, what: &str, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("timed out after {timeout:?} waiting for {what} to exit");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Follows a `WatchRun` stream, calling `on_epoch` for each epoch, until it returns true;
/// returns every epoch seen. Fails the test when that takes longer than `timeout` or the
/// run ends first.
pub async fn watch_until(
    stream: &mut tonic::Streaming<praxis_proto::grpc::RunEvent>,
    what: &str,
    timeout: Duration,
    mut on_epoch: impl FnMut(&EpochMetrics) -> bool,
) -> Vec<EpochMetrics> {
    let deadline = tokio::time::Instant::now() + timeout;
    let mut epochs = Vec::new();
    loop {
        let message = tokio::time::timeout_at(deadline, stream.message())
            .await
            .unwrap_or_else(|_| panic!("timed out after {timeout:?} waiting for {what}; epochs seen: {epochs:?}"));
        match message.expect("the watch stream should not fail").and_then(|m| m.event) {
            Some(run_event::Event::Epoch(epoch)) => {
                let done = on_epoch(&epoch);
                epochs.push(epoch);
                if done {
                    return epochs;
                }
            }
            Some(run_event::Event::State(status)) if status.state != RunState::Running as i32 => {
                panic!("the run ended before {what}: {status:?}")
            }
            Some(_) => {}
            None => panic!("the watch stream ended before {what}"),
        }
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
        seed: Some(7),
        run_id: format!("{run_id}-{}", std::process::id()),
        // Pinned: the update's threads change its rounding, and so the run.
        learner_threads: LEARNER_THREADS,
        ..Default::default()
    }
}

/// The update threads of every test run: the runs a test's thresholds were measured on do
/// not depend on the machine's core count.
pub const LEARNER_THREADS: u32 = 2;

/// A learning test's spec: 2 actors, 4096 env steps per epoch, a unique run id; the
/// algo's own fields (skills, overrides) are the caller's.
#[allow(dead_code)]
pub fn learning_spec(run_id: &str, task: &str, variant: &str, algo: &str, epochs: u32, seed: u64) -> RunSpec {
    RunSpec {
        run_id: format!("{run_id}-{}", std::process::id()),
        task: task.into(),
        variant: variant.into(),
        algo: algo.into(),
        actors: 2,
        epochs,
        steps_per_epoch: 4096,
        seed: Some(seed),
        learner_threads: LEARNER_THREADS,
        ..Default::default()
    }
}

/// Starts every spec at once on the coordinator of `client` and follows each run to its
/// end; the epochs and final status of each, in the order given.
pub async fn run_all(client: &ControlClient<Channel>, specs: Vec<RunSpec>) -> Vec<(Vec<EpochMetrics>, RunStatus)> {
    let mut runs = Vec::new();
    for spec in specs {
        let mut client = client.clone();
        let status = start(&mut client, spec).await;
        runs.push(tokio::spawn(async move { watch_to_end(&mut client, &status.run_id, |_| {}).await }));
    }
    let mut ended = Vec::new();
    for run in runs {
        ended.push(run.await.expect("a watched run"));
    }
    ended
}

/// Mean success of the last `n` epochs minus that of the first `n`.
pub fn success_gain(epochs: &[EpochMetrics], n: usize) -> f64 {
    let rates: Vec<f64> = epochs.iter().map(|e| e.success_rate).collect();
    mean(&rates[rates.len() - n..]) - mean(&rates[..n])
}

/// The gains of several seeds' runs: each seed's gain is printed, their mean must exceed
/// `margin`.
pub fn assert_mean_gain(what: &str, runs: &[(Vec<EpochMetrics>, RunStatus)], n: usize, margin: f64) {
    let gains: Vec<f64> = runs.iter().map(|(epochs, _)| success_gain(epochs, n)).collect();
    for (epochs, status) in runs {
        let rates: Vec<f64> = epochs.iter().map(|e| e.success_rate).collect();
        println!("{what}, {}: success per epoch {rates:?}", status.run_id);
    }
    println!("{what}: gains per seed {gains:?}, mean {:.4}", mean(&gains));
    assert!(mean(&gains) > margin, "{what}: mean gain {:.4} over the seeds (each: {gains:?}) is not above {margin}", mean(&gains));
}

/// The mean of `values` (NaN for none).
#[allow(dead_code)]
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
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

/// Every file under the iceoryx2 root and /dev/shm of run `run_id`: its names carry
/// `px_<run_id>_`, so a run whose id ends another's (`race-1` in `snapshot-race-1`) is not
/// taken for it.
pub fn files_mentioning(run_id: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), praxis_proto::services::iceoryx2_root()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(entry.path());
            } else if entry.file_name().to_string_lossy().contains(&format!("px_{run_id}_")) {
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

/// The tests' block skills: `praxis pretrain`'s settings on 600 episodes rather than the
/// main job's 40 000, which CI never makes (3000 VAE steps; about 3 minutes on 2 cores,
/// once: the file is cached under the target folder). Smaller skills (300 episodes, 1500
/// steps) learned nothing measurable in 40 epochs of DSR on downstream slippery_push.
pub const PRETRAIN: &[&str] = &["pretrain", "--dataset", "block", "--episodes", "600"];

/// The skills file, made once per test binary (and cached under the target folder).
pub fn block_skills() -> &'static PathBuf {
    static SKILLS: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SKILLS.get_or_init(|| pretrain_skills(&[]))
}

/// The multi-resolution skills file of the block dataset (`--horizons 5,10,20`), made once
/// per test binary (and cached under the target folder). 1000 VAE steps rather than the
/// default 3000: the three resolutions cost 3.3× a one-resolution pretraining per step
/// (measured: 32 s against 9.7 s for 100 steps on 2 cores), and 3000 would add ~16 min
/// to CI.
#[allow(dead_code)]
pub fn block_multires_skills() -> &'static PathBuf {
    static SKILLS: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SKILLS.get_or_init(|| pretrain_skills(&["--horizons", "5,10,20", "--steps", "1000"]))
}

/// The cache the tests' skills are made in, and the skills root of a [`TestServer`].
pub fn skills_root() -> PathBuf {
    let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("praxis-cache");
    std::fs::create_dir_all(&cache).unwrap();
    cache
}

/// Runs `praxis pretrain` on the block dataset with `extra` arguments; the skills file's path.
fn pretrain_skills(extra: &[&str]) -> PathBuf {
    let cache = skills_root();
    let output =
        std::process::Command::new(PRAXIS).args(PRETRAIN).args(extra).arg("--cache-dir").arg(&cache).output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "pretrain failed: {stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let line = stdout.lines().find(|l| l.starts_with("skills: ") || l.starts_with("cached skills: ")).expect("pretrain names its file");
    let path = line.split_once("skills: ").unwrap().1.split(" (").next().unwrap();
    PathBuf::from(path)
}

/// Reports that `what` was skipped because `why`: on stderr, written past the test
/// harness's capture so a passing test shows it, and as a line `what: why` of the file
/// `$PRAXIS_SKIP_LOG` where it is set (`.ci/run` sets it and lists the skips at its end).
pub fn skipped(what: &str, why: &str) {
    use std::io::Write;
    let line = format!("SKIPPED {what}: {why}\n");
    let _ = std::io::stderr().write_all(line.as_bytes());
    if let Some(log) = std::env::var_os("PRAXIS_SKIP_LOG") {
        let file = std::fs::OpenOptions::new().create(true).append(true).open(&log);
        if let Ok(mut file) = file {
            let _ = file.write_all(format!("{what}: {why}\n").as_bytes());
        }
    }
}

/// For a test that cannot run on this machine: a failure saying why, unless the variable
/// `skip_var` is set, when it is reported as skipped ([`skipped`]) instead. Returns when
/// the test is to be skipped.
pub fn cannot_run(skip_var: &str, what: &str, why: &str) {
    if std::env::var_os(skip_var).is_some() {
        skipped(what, &format!("{why} ({skip_var} is set)"));
    } else {
        panic!("{what} cannot run here: {why}. Set {skip_var}=1 to skip it (it is then reported as skipped)");
    }
}
