//! Runs and their processes: launching the learner and the actors, watching them, telling
//! the learner when an actor is gone, stopping a run cleanly.

use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use praxis_proto::config::RunConfig;
use praxis_proto::grpc::{EpochMetrics, ProcessStatus, RunEvent, RunState, RunStatus, run_event};
use praxis_proto::report::{EpochReport, LearnerCommand, LearnerReport};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::process::{Child, ChildStdin};
use tokio::sync::{broadcast, watch};
use tracing::{info, warn};

use crate::cleanup;

mod config_file;
mod hosts;
mod window;
pub use crate::process::SuperviseError;
use crate::process::{command, describe_exit, open_pidfd, rand_suffix, random_instance, signal_child, spawn, spawn_actor};
pub use window::EPOCH_WINDOW;

/// How long processes get between SIGTERM and SIGKILL.
pub const TERMINATE_GRACE: Duration = Duration::from_secs(5);

/// Restarts of one actor before the coordinator gives up on it (the run goes on without it).
pub const MAX_ACTOR_RESTARTS: u32 = 5;

/// An actor process that lived this long before it died starts the restart count and the
/// backoff afresh: the cap stops a crash loop, not a fleet whose actors die now and then
/// (a machine's OOM killer, an operator, `praxis bench chaos`).
pub const RESTART_COUNT_RESET: Duration = Duration::from_secs(10);

/// Wait before restart `n` (from 0): 250 ms, doubling, at most 8 s.
pub fn restart_backoff(n: u32) -> Duration {
    Duration::from_millis(250u64.saturating_mul(1 << n.min(5))).min(Duration::from_secs(8))
}

/// What the coordinator knows of one run; guarded by the run's mutex.
#[derive(Debug)]
struct Record {
    state: RunState,
    epochs: Vec<EpochMetrics>,
    processes: Vec<ProcessStatus>,
    /// A pidfd of every live child by pid, opened while it was unreaped: a signal goes to
    /// the process itself, never to another that reused its pid after it exited.
    pidfds: std::collections::BTreeMap<u32, std::os::fd::OwnedFd>,
    events: Vec<String>,
    error: String,
    stopping: bool,
    learner_finished: bool,
    /// The learner's fleet: actors `0..fleet` (the coordinator's own first, then the hosts').
    fleet: u32,
    /// The coordinator's own actors: how many are wanted, and how many run now (ids
    /// `0..local_running`; a change waits for the next epoch boundary, as every scale).
    local: u32,
    local_running: u32,
    /// Actor hosts that joined the run, in join order; a lost one stays, not connected.
    hosts: Vec<crate::host_slot::HostSlot>,
    /// Processes started so far per actor id (a restart or a scale-up starts a new one).
    incarnations: Vec<u32>,
}

impl Record {
    /// The incarnation number of the next process of `actor_id` (and counts it), whether
    /// the coordinator or a host runs it.
    fn next_incarnation(&mut self, actor_id: u32) -> u32 {
        let index = actor_id as usize;
        if self.incarnations.len() <= index {
            self.incarnations.resize(index + 1, 0);
        }
        self.incarnations[index] += 1;
        self.incarnations[index] - 1
    }

    /// The fleet the learner should have: the own actors and every connected host's.
    fn wanted_fleet(&self) -> u32 {
        self.local + self.hosts.iter().filter(|h| h.connected).map(|h| h.target).sum::<u32>()
    }
}

/// One run.
pub struct RunHandle {
    pub config: RunConfig,
    launch: LaunchConfig,
    record: Mutex<Record>,
    events: broadcast::Sender<RunEvent>,
    learner_stdin: tokio::sync::Mutex<Option<ChildStdin>>,
    done: watch::Sender<bool>,
    /// When this coordinator started (or found) the run: hosts join the newest one.
    pub(crate) started_at: std::time::Instant,
    /// The learner side of the host relay, made when the first host joins.
    pub(crate) relay: Mutex<Option<Arc<crate::relay::Relay>>>,
    /// Set when the learner is gone: the hosts are told the run ended.
    pub(crate) ending: watch::Sender<bool>,
    /// Open WatchRun streams.
    watchers: Arc<std::sync::atomic::AtomicUsize>,
    /// Held while a Checkpoint call copies a snapshot: one at a time per run.
    pub(crate) snapshotting: tokio::sync::Mutex<()>,
    /// What every host's Join gets: the frames the learner takes and the skills file's
    /// bytes, read once for the run (`crate::hosts`).
    pub(crate) joining: tokio::sync::OnceCell<Arc<crate::host_slot::JoinKit>>,
}

/// One open WatchRun stream of a run; dropping it frees its place.
pub struct Watcher(Arc<std::sync::atomic::AtomicUsize>);

impl Drop for Watcher {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

/// An epoch row of metrics.csv as the control plane reports it.
pub fn epoch_metrics(report: EpochReport) -> EpochMetrics {
    EpochMetrics {
        epoch: report.epoch,
        policy_version: report.policy_version,
        env_steps: report.env_steps,
        actor_reported_steps: report.actor_reported_steps,
        total_env_steps: report.total_env_steps,
        segments_accepted: report.segments_accepted,
        rejected_stale: report.rejected_stale,
        rejected_malformed: report.rejected_malformed,
        episodes: report.episodes,
        success_rate: report.success_rate,
        episodic_return: report.episodic_return,
        episode_length: report.episode_length,
        scalars: report.scalars.into_iter().collect(),
        contributing_actors: report.contributing_actors,
    }
}

fn is_terminal(state: RunState) -> bool {
    matches!(state, RunState::Completed | RunState::Stopped | RunState::Failed)
}

/// Events a run keeps: its first (how it started) and the newest after it; the run's
/// logs have them all.
pub const MAX_EVENTS: usize = 256;

/// Appends `text` to a run's events, dropping the oldest after the first past [`MAX_EVENTS`].
fn push_event(events: &mut Vec<String>, text: String) {
    if events.len() >= MAX_EVENTS {
        events.remove(1);
    }
    events.push(text);
}

impl Record {
    /// The record of a run in `state`: its epochs so far, its processes alive now (a pidfd
    /// kept of each), its first event and error, and `actors` of the coordinator's own.
    fn new(state: RunState, epochs: Vec<EpochMetrics>, processes: Vec<ProcessStatus>, event: String, error: String, actors: u32) -> Self {
        Self {
            state,
            epochs,
            pidfds: processes.iter().filter_map(|p| Some((p.pid, open_pidfd(p.pid)?))).collect(),
            processes,
            events: vec![event],
            error,
            stopping: false,
            learner_finished: state == RunState::Completed,
            fleet: actors,
            local: actors,
            local_running: actors,
            hosts: Vec::new(),
            incarnations: vec![1; actors as usize],
        }
    }

    /// Whether the run is ending: stopped, finished, or its learner gone.
    fn ending(&self) -> bool {
        self.stopping || self.learner_finished || is_terminal(self.state) || !self.processes[0].alive
    }

    /// Keeps a pidfd of the child `pid` just spawned.
    fn track(&mut self, pid: u32) {
        if let Some(fd) = open_pidfd(pid) {
            self.pidfds.insert(pid, fd);
        }
    }
}

/// Sends `signal` to the process if the record still lists it alive: through its pidfd
/// (a process that exited meanwhile gets nothing, whoever has its pid now), else kill(2).
fn signal_if_alive(record: &Record, index: usize, signal: libc::c_int) {
    let process = &record.processes[index];
    if process.alive {
        signal_child(process.pid, record.pidfds.get(&process.pid), signal);
    }
}

impl RunHandle {
    /// The one constructor: a run of `config` with `record`, its learner's stdin if it has
    /// a learner, and whether it has ended already (a run found in the store).
    fn new(config: RunConfig, launch: &LaunchConfig, record: Record, learner_stdin: Option<ChildStdin>, ended: bool) -> Arc<Self> {
        let (events, _) = broadcast::channel(if ended { 16 } else { 1024 });
        Arc::new(RunHandle {
            snapshotting: tokio::sync::Mutex::new(()),
            joining: tokio::sync::OnceCell::new(),
            learner_stdin: tokio::sync::Mutex::new(learner_stdin),
            record: Mutex::new(record),
            events,
            done: watch::channel(ended).0,
            config,
            launch: launch.clone(),
            watchers: Arc::default(),
            started_at: std::time::Instant::now(),
            relay: Mutex::new(None),
            ending: watch::channel(ended).0,
        })
    }

    /// A place for one more WatchRun stream, if fewer than `limit` are open.
    pub fn add_watcher(&self, limit: usize) -> Option<Watcher> {
        use std::sync::atomic::Ordering;
        self.watchers.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |open| (open < limit).then_some(open + 1)).ok()?;
        Some(Watcher(self.watchers.clone()))
    }

    /// A snapshot for `GetRun`.
    pub fn status(&self) -> RunStatus {
        let record = self.record.lock().expect("run record lock");
        RunStatus {
            run_id: self.config.run_id.clone(),
            state: record.state as i32,
            epoch: record.epochs.last().map_or(0, |e| e.epoch),
            epochs_total: self.config.epochs,
            run_dir: self.config.run_dir.display().to_string(),
            processes: record.processes.clone(),
            events: record.events.clone(),
            last_epoch: record.epochs.last().cloned(),
            error: record.error.clone(),
            spec: Some(crate::spec::to_spec(&self.config)),
            hosts: record.hosts.iter().map(|h| h.status(&self.config.run_id)).collect(),
        }
    }

    /// Every finished epoch so far, and a receiver of what comes next (subscribed before
    /// the snapshot, so nothing falls between them).
    pub fn watch(&self) -> (Vec<EpochMetrics>, RunStatus, broadcast::Receiver<RunEvent>) {
        let receiver = self.events.subscribe();
        let epochs = self.record.lock().expect("run record lock").epochs.clone();
        (epochs, self.status(), receiver)
    }

    pub fn is_finished(&self) -> bool {
        *self.done.borrow()
    }

    /// Waits until the run has ended and its resources are cleaned.
    pub async fn wait_done(&self) {
        let mut done = self.done.subscribe();
        let _ = done.wait_for(|d| *d).await;
    }

    pub(crate) fn event(&self, text: String) {
        info!(run_id = self.config.run_id, "{text}");
        push_event(&mut self.record.lock().expect("run record lock").events, text);
    }

    pub(crate) fn broadcast_state(&self) {
        let _ = self.events.send(RunEvent { event: Some(run_event::Event::State(self.status())) });
    }

    pub(crate) async fn tell_learner(&self, command: &LearnerCommand) {
        write_command(&mut *self.learner_stdin.lock().await, command).await;
    }

    /// Asks every process to stop, and waits for the run to end (SIGKILL after the grace).
    pub async fn stop(&self) {
        {
            let mut record = self.record.lock().expect("run record lock");
            if is_terminal(record.state) {
                return;
            }
            record.stopping = true;
        }
        self.event("stop requested".into());
        self.tell_learner(&LearnerCommand::Stop).await;
        self.signal_all(libc::SIGTERM);
        if tokio::time::timeout(TERMINATE_GRACE * 3, self.wait_done()).await.is_err() {
            warn!(run_id = self.config.run_id, "run did not end in time; killing its processes");
            self.signal_all(libc::SIGKILL);
            // Killed processes end at once; a supervision that still does not end is a bug,
            // and a StopRun (or a server's shutdown) does not wait on it without end.
            if tokio::time::timeout(TERMINATE_GRACE * 2, self.wait_done()).await.is_err() {
                tracing::error!(run_id = self.config.run_id, "the run's supervision did not end after SIGKILL; no longer waiting for it");
                self.event("the run's supervision did not end after SIGKILL; no longer waiting for it".into());
            }
        }
    }

    /// Whether the run still wants its own actors' processes (a new one started after the
    /// run began to end, which the end's signals may have missed, is killed by its caller).
    fn wants_actors(&self) -> bool {
        !self.record.lock().expect("run record lock").ending()
    }

    fn signal_all(&self, signal: libc::c_int) {
        let record = self.record.lock().expect("run record lock");
        for index in 0..record.processes.len() {
            signal_if_alive(&record, index, signal);
        }
    }

    fn signal_actors(&self, signal: libc::c_int) {
        let record = self.record.lock().expect("run record lock");
        for index in 1..record.processes.len() {
            signal_if_alive(&record, index, signal);
        }
    }

    fn mark_exited(&self, index: usize, exit: String) {
        let mut record = self.record.lock().expect("run record lock");
        let pid = record.processes[index].pid;
        record.pidfds.remove(&pid);
        let process = &mut record.processes[index];
        process.alive = false;
        process.exit = exit;
    }

    /// The incarnation number of the next process of `actor_id` (and counts it).
    fn next_incarnation(&self, actor_id: u32) -> u32 {
        self.record.lock().expect("run record lock").next_incarnation(actor_id)
    }

    /// Asks for `actors` of the coordinator's own actors from the next epoch boundary (the
    /// learner's fleet is those and every connected host's).
    pub async fn request_scale(&self, actors: u32) -> Result<(), String> {
        // The fleet is computed and sent under the pipe's lock: two requests at once (two
        // hosts joining) would otherwise reach the learner in the other order, and it keeps
        // the last.
        let mut stdin = self.learner_stdin.lock().await;
        let fleet = {
            let mut record = self.record.lock().expect("run record lock");
            let hosts = record.wanted_fleet() - record.local;
            if actors + hosts > self.config.fleet_limit() {
                return Err(format!(
                    "actors = {actors}: with the hosts' {hosts} the fleet would pass the run's max_actors = {}",
                    self.config.fleet_limit()
                ));
            }
            record.local = actors;
            record.wanted_fleet()
        };
        self.event(format!("scale to {actors} actors requested (at the next epoch boundary)"));
        write_command(&mut stdin, &LearnerCommand::Scale { actors: fleet }).await;
        Ok(())
    }

    /// Asks the learner for the fleet the own actors and the connected hosts make, from
    /// the next epoch boundary (a host joined, was lost or was scaled).
    pub(crate) async fn request_fleet(&self, why: String) {
        // Under the pipe's lock, as in `request_scale`: the last size sent is the newest.
        let mut stdin = self.learner_stdin.lock().await;
        let fleet = self.record.lock().expect("run record lock").wanted_fleet();
        self.event(format!("{why}: fleet of {fleet} actors requested (at the next epoch boundary)"));
        if fleet > 0 {
            write_command(&mut stdin, &LearnerCommand::Scale { actors: fleet }).await;
        }
    }

    /// The learner applied a scale: start the new own actors, stop the ones beyond their
    /// count, and give every connected host its actor ids (the own ones first, then the
    /// hosts in join order; a host whose ids change restarts its actors as new incarnations).
    async fn apply_scale(self: &Arc<Self>, actors: u32, from_version: u64) {
        let (old, new_local, old_fleet, started_on_hosts, running) = {
            let mut record = self.record.lock().expect("run record lock");
            let old_fleet = record.fleet;
            let old = record.local_running;
            let new_local = record.local.min(actors);
            record.fleet = actors;
            record.local_running = new_local;
            let started = assign_hosts(&mut record, new_local, actors);
            (old, new_local, old_fleet, started, !(record.stopping || is_terminal(record.state)))
        };
        self.event(format!("fleet is {actors} actors from version {from_version} (was {old_fleet})"));
        if !running {
            return;
        }
        for &(actor_id, incarnation) in &started_on_hosts {
            self.tell_learner(&LearnerCommand::ActorStarted { actor_id, incarnation }).await;
        }
        for actor_id in old..new_local {
            let incarnation = self.next_incarnation(actor_id);
            match spawn_actor(&self.launch.exe, &self.config.run_dir, actor_id, incarnation, false) {
                Ok(child) => {
                    let index = actor_id as usize + 1;
                    {
                        let mut record = self.record.lock().expect("run record lock");
                        let process = ProcessStatus {
                            role: "actor".into(),
                            actor_id,
                            pid: child.id().unwrap_or(0),
                            alive: true,
                            exit: String::new(),
                        };
                        record.track(process.pid);
                        if record.processes.len() <= index {
                            record.processes.resize(index, ProcessStatus::default());
                            record.processes.push(process);
                        } else {
                            record.processes[index] = process;
                        }
                    }
                    let mut child = child;
                    if !self.wants_actors() {
                        let _ = child.start_kill();
                    }
                    tokio::spawn(watch_actor(self.clone(), index, child));
                    // The id may have been a host's, or an earlier process's: only this
                    // incarnation counts from now on.
                    self.tell_learner(&LearnerCommand::ActorStarted { actor_id, incarnation }).await;
                }
                Err(e) => self.event(format!("actor {actor_id} not started: {e}")),
            }
        }
        let record = self.record.lock().expect("run record lock");
        for actor_id in new_local..old {
            signal_if_alive(&record, actor_id as usize + 1, libc::SIGTERM);
        }
        drop(record);
        self.broadcast_state();
    }

    fn actors_alive(&self) -> usize {
        self.record.lock().expect("run record lock").processes[1..].iter().filter(|p| p.alive).count()
    }
}

/// Reads the epoch rows of a run's metrics.csv (the fixed columns) for a discovered run.
fn read_metrics(run_dir: &Path) -> Vec<EpochMetrics> {
    let path = run_dir.join("metrics.csv");
    if !path.exists() {
        return Vec::new();
    }
    match praxis_proto::metrics::read(&path) {
        Ok(rows) => window::newest(rows).map(epoch_metrics).collect(),
        Err(error) => {
            warn!(%error, "a rediscovered run's metrics are unreadable; listing it without epochs");
            Vec::new()
        }
    }
}

/// A run found in the run store by a coordinator that did not start it (the one that did
/// is gone): finished if every epoch is in its metrics, otherwise failed and resumable.
pub fn discovered(config: RunConfig, launch: &LaunchConfig) -> Arc<RunHandle> {
    let epochs = read_metrics(&config.run_dir);
    let last = epochs.last().map_or(0, |e| e.epoch);
    let (state, error) = if last >= config.epochs {
        (RunState::Completed, String::new())
    } else {
        (
            RunState::Failed,
            format!("interrupted after epoch {last} of {}: the coordinator that ran it is gone (ResumeRun continues it)", config.epochs),
        )
    };
    let record = Record::new(state, epochs, Vec::new(), "discovered in the run store".into(), error, 0);
    RunHandle::new(config, launch, record, None, true)
}

/// How the coordinator launches processes.
#[derive(Debug, Clone)]
pub struct LaunchConfig {
    /// The `praxis` executable (it has the hidden `learner` and `actor` subcommands).
    pub exe: PathBuf,
}

/// Creates the run directory (owner-only), writes `config.toml`, cleans any leftovers of
/// an earlier run with the same id, launches the learner and the actors, and supervises
/// them until the run ends.
pub async fn launch(config: RunConfig, launch: &LaunchConfig) -> Result<Arc<RunHandle>, SuperviseError> {
    start(config, launch, false).await
}

/// Launches a run again from its directory's latest checkpoint (`learner --resume`);
/// `config` may differ from the stored one in its actor count.
pub async fn resume(config: RunConfig, launch: &LaunchConfig) -> Result<Arc<RunHandle>, SuperviseError> {
    start(config, launch, true).await
}

async fn start(mut config: RunConfig, launch: &LaunchConfig, resume: bool) -> Result<Arc<RunHandle>, SuperviseError> {
    // A resumed run's earlier launch, whose leftovers the sweep below takes too.
    let earlier = resume.then(|| config.instance.clone());
    config.instance = random_instance();
    let run_dir = config.run_dir.clone();
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SuperviseError::Io { path, source }
    };
    if !resume && run_dir.join("config.toml").exists() {
        return Err(SuperviseError::RunDirInUse(run_dir));
    }
    std::fs::DirBuilder::new().recursive(true).mode(0o700).create(run_dir.join("logs")).map_err(io(&run_dir))?;
    // Nothing the run writes follows a link planted in its folder.
    let logs = run_dir.join("logs");
    if std::fs::symlink_metadata(&logs).map_err(io(&logs))?.file_type().is_symlink() {
        return Err(SuperviseError::Io { path: logs, source: std::io::Error::other("a symlink, not the run's own folder") });
    }
    let config_path = run_dir.join("config.toml");
    match config_file::write_config(&run_dir, &config.to_toml(), resume) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && !resume => return Err(SuperviseError::RunDirInUse(run_dir)),
        other => other.map_err(io(&config_path))?,
    }
    let run_id = config.run_id.clone();
    let instances: Vec<String> = earlier.into_iter().chain([config.instance.clone()]).collect();
    cleanup::bounded("the leftovers of the run's earlier launch", cleanup::CLEANUP_WAIT, move || {
        instances.iter().for_each(|instance| drop(cleanup::remove_run_resources(&run_id, instance)))
    })
    .await;

    let run_dir_arg = run_dir.display().to_string();
    let mut learner_args = vec!["learner".to_string(), "--run-dir".into(), run_dir_arg.clone()];
    let learner_log = if resume {
        learner_args.push("--resume".into());
        run_dir.join(format!("logs/learner-resumed-{}.log", std::process::id() ^ rand_suffix()))
    } else {
        run_dir.join("logs/learner.log")
    };
    let mut learner_cmd = command(&launch.exe, &learner_args, &learner_log)?;
    learner_cmd.stdin(Stdio::piped()).stdout(Stdio::piped());
    let mut learner = spawn(learner_cmd, "learner".into())?;
    let mut processes =
        vec![ProcessStatus { role: "learner".into(), actor_id: 0, pid: learner.id().unwrap_or(0), alive: true, exit: String::new() }];
    let mut actors = Vec::new();
    for actor_id in 0..config.actors {
        // Children are killed on drop: a failed spawn leaves nothing of the run behind.
        let child = spawn_actor(&launch.exe, &run_dir, actor_id, 0, resume)?;
        processes.push(ProcessStatus { role: "actor".into(), actor_id, pid: child.id().unwrap_or(0), alive: true, exit: String::new() });
        actors.push(child);
    }
    let event = if resume { format!("resumed with {} actors", config.actors) } else { format!("started with {} actors", config.actors) };
    let record = Record::new(RunState::Running, Vec::new(), processes, event, String::new(), config.actors);
    let stdin = learner.stdin.take();
    let handle = RunHandle::new(config, launch, record, stdin, false);
    let stdout = learner.stdout.take().expect("the learner's stdout should be piped");
    let reports = tokio::spawn(read_reports(handle.clone(), BufReader::new(stdout)));
    let actor_tasks: Vec<_> =
        actors.into_iter().enumerate().map(|(i, child)| tokio::spawn(watch_actor(handle.clone(), i + 1, child))).collect();
    tokio::spawn(watch_learner(handle.clone(), learner, reports, actor_tasks));
    Ok(handle)
}

async fn read_reports(handle: Arc<RunHandle>, stdout: BufReader<tokio::process::ChildStdout>) {
    let mut lines = stdout.lines();
    while let Ok(Some(line)) = lines.next_line().await {
        match LearnerReport::from_line(&line) {
            None => {}
            Some(Err(e)) => warn!(run_id = handle.config.run_id, error = %e, "unreadable learner report"),
            Some(Ok(LearnerReport::Ready { policy_version, notes })) => {
                for note in notes {
                    handle.event(note);
                }
                handle.event(format!("learner ready at version {policy_version}"));
            }
            Some(Ok(LearnerReport::Epoch(report))) => {
                let metrics = epoch_metrics(report);
                window::push_epoch(&mut handle.record.lock().expect("run record lock").epochs, metrics.clone());
                let _ = handle.events.send(RunEvent { event: Some(run_event::Event::Epoch(metrics)) });
            }
            Some(Ok(LearnerReport::Finished { epochs })) => {
                handle.record.lock().expect("run record lock").learner_finished = true;
                handle.event(format!("learner finished after {epochs} epochs"));
            }
            Some(Ok(LearnerReport::Scaled { actors, from_version })) => handle.apply_scale(actors, from_version).await,
            Some(Ok(LearnerReport::Stalled { actor_id, policy_version, waited_s })) if handle.host_of(actor_id).is_some() => {
                // A host's actor: the host replaces it with a new incarnation.
                handle.event(format!("waiting on actor {actor_id} for {waited_s:.0} s at version {policy_version}: stalled, replacing it"));
                handle.restart_host_actor(actor_id, false).await;
            }
            Some(Ok(LearnerReport::Stalled { actor_id, policy_version, waited_s })) => {
                // Alive but stuck (stopped, a step that never returns, a deadlock): kill it;
                // its watcher reports the exit and restarts it as a new incarnation.
                handle.event(format!("waiting on actor {actor_id} for {waited_s:.0} s at version {policy_version}: stalled, killing it"));
                let record = handle.record.lock().expect("run record lock");
                let index = actor_id as usize + 1;
                if index < record.processes.len() {
                    signal_if_alive(&record, index, libc::SIGKILL);
                }
            }
            Some(Ok(LearnerReport::Failed { reason })) => {
                handle.record.lock().expect("run record lock").error = reason.clone();
                handle.event(format!("learner failed: {reason}"));
            }
        }
    }
}

/// Waits on an actor; a crash while the run goes on is reported to the learner and the
/// actor is restarted after a backoff (it picks up the current weights from the weights
/// service's history at once), up to [`MAX_ACTOR_RESTARTS`] times in a row (a process that
/// lived [`RESTART_COUNT_RESET`] resets the count).
async fn watch_actor(handle: Arc<RunHandle>, index: usize, mut child: Child) {
    let actor_id = (index - 1) as u32;
    let mut restarts = 0u32;
    let mut started = tokio::time::Instant::now();
    loop {
        let status = child.wait().await;
        if started.elapsed() >= RESTART_COUNT_RESET {
            restarts = 0;
        }
        let exit = describe_exit(&status);
        handle.mark_exited(index, exit.clone());
        let running = |handle: &RunHandle| {
            let record = handle.record.lock().expect("run record lock");
            !record.ending() && actor_id < record.local_running
        };
        let clean = status.as_ref().is_ok_and(ExitStatus::success);
        if clean || !running(&handle) {
            return;
        }
        handle.event(format!("actor {actor_id} exited: {exit}"));
        handle.tell_learner(&LearnerCommand::ActorExited { actor_id, reason: exit }).await;
        // Free what the dead process held; live nodes are untouched.
        let (run_id, instance) = (handle.config.run_id.clone(), handle.config.instance.clone());
        cleanup::bounded("a dead actor's dead-node cleanup", cleanup::CLEANUP_WAIT, move || cleanup::remove_dead_nodes(&run_id, &instance))
            .await;
        handle.broadcast_state();
        if restarts >= MAX_ACTOR_RESTARTS {
            handle.event(format!("actor {actor_id} not restarted: it crashed {} times", restarts + 1));
            handle.tell_learner(&LearnerCommand::ActorAbandoned { actor_id }).await;
            return;
        }
        let backoff = restart_backoff(restarts);
        tokio::time::sleep(backoff).await;
        if !running(&handle) {
            return;
        }
        restarts += 1;
        let incarnation = handle.next_incarnation(actor_id);
        match spawn_actor(&handle.launch.exe, &handle.config.run_dir, actor_id, incarnation, false) {
            Ok(new_child) => {
                {
                    let mut record = handle.record.lock().expect("run record lock");
                    record.track(new_child.id().unwrap_or(0));
                    let process = &mut record.processes[index];
                    process.pid = new_child.id().unwrap_or(0);
                    process.alive = true;
                    process.exit = String::new();
                }
                child = new_child;
                // Recorded only now: the end of the run may have signalled every process
                // it knew between the spawn and here, so this one goes if the run is ending.
                if !running(&handle) {
                    let _ = child.start_kill();
                }
                started = tokio::time::Instant::now();
                handle.event(format!("actor {actor_id} restarted (incarnation {incarnation}) after {} ms", backoff.as_millis()));
                handle.tell_learner(&LearnerCommand::ActorStarted { actor_id, incarnation }).await;
                handle.broadcast_state();
            }
            Err(e) => {
                handle.event(format!("actor {actor_id} not restarted: {e}"));
                handle.tell_learner(&LearnerCommand::ActorAbandoned { actor_id }).await;
                return;
            }
        }
    }
}

/// How long the end of a run waits for the learner's last report lines after its exit
/// (its stdout closes with it; only a process it left behind could hold the pipe open).
const REPORTS_DRAIN: Duration = Duration::from_secs(5);

async fn watch_learner(
    handle: Arc<RunHandle>,
    mut learner: Child,
    reports: tokio::task::JoinHandle<()>,
    actor_tasks: Vec<tokio::task::JoinHandle<()>>,
) {
    let status = learner.wait().await;
    // The report reader is its own task: under load it can still be behind the exit. The
    // run's end state depends on the `Finished` line, so read every line the learner wrote
    // before judging it (a learner that exits 0 was otherwise once judged Failed).
    let _ = tokio::time::timeout(REPORTS_DRAIN, reports).await;
    let exit = describe_exit(&status);
    handle.mark_exited(0, exit.clone());
    *handle.learner_stdin.lock().await = None;
    // Actors exit on the final weights; anything still running after the grace is stopped.
    let deadline = tokio::time::Instant::now() + TERMINATE_GRACE;
    while handle.actors_alive() > 0 && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    if handle.actors_alive() > 0 {
        handle.signal_actors(libc::SIGTERM);
        let deadline = tokio::time::Instant::now() + TERMINATE_GRACE;
        while handle.actors_alive() > 0 && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        handle.signal_actors(libc::SIGKILL);
    }
    for task in actor_tasks {
        let _ = task.await;
    }
    // The hosts end their actors and services first (on one machine the sweep below
    // would take their files from under them), then the relay's node goes.
    handle.ending.send_replace(true);
    let deadline = tokio::time::Instant::now() + TERMINATE_GRACE;
    while handle.record.lock().expect("run record lock").hosts.iter().any(|h| h.connected) && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let relay = handle.relay.lock().expect("relay lock").take();
    if let Some(relay) = relay {
        cleanup::bounded("the host relay's end", cleanup::CLEANUP_WAIT, move || relay.stop()).await;
    }
    let (run_id, instance) = (handle.config.run_id.clone(), handle.config.instance.clone());
    let swept =
        cleanup::bounded("the ended run's sweep", cleanup::CLEANUP_WAIT, move || cleanup::remove_ended_run_resources(&run_id, &instance))
            .await
            .unwrap_or_default();
    if !swept.is_empty() {
        handle.event(format!("removed {} leftover shared-memory files", swept.len()));
    }
    {
        let mut record = handle.record.lock().expect("run record lock");
        let clean = status.as_ref().is_ok_and(ExitStatus::success);
        record.state = if record.stopping {
            RunState::Stopped
        } else if clean && record.learner_finished {
            RunState::Completed
        } else {
            if record.error.is_empty() {
                record.error = format!("learner {exit}");
            }
            RunState::Failed
        };
        let text = format!("run {:?}; learner {exit}", record.state);
        push_event(&mut record.events, text);
    }
    handle.broadcast_state();
    handle.done.send_replace(true);
}

/// At an epoch boundary with the learner's fleet `fleet` and own actors `0..first`: gives
/// every connected host its ids ([`crate::host_slot::layout`]); a host whose ids changed gets new
/// incarnations for all of them (its old processes are replaced). Returns the (id,
/// incarnation) started.
fn assign_hosts(record: &mut Record, first: u32, fleet: u32) -> Vec<(u32, u32)> {
    let wanted = crate::host_slot::layout(first, fleet, &record.hosts.iter().map(|h| (h.connected, h.target)).collect::<Vec<_>>());
    let mut started = Vec::new();
    for (index, range) in wanted.into_iter().enumerate() {
        let ids: Vec<u32> = range.map(|r| r.collect()).unwrap_or_default();
        if record.hosts[index].actors.iter().map(|a| a.0).eq(ids.iter().copied()) {
            continue;
        }
        let actors: Vec<(u32, u32)> = ids.iter().map(|&id| (id, record.next_incarnation(id))).collect();
        let host = &mut record.hosts[index];
        host.actors = actors.clone();
        host.assign.send_replace(actors.clone());
        started.extend(actors);
    }
    started
}

/// Writes `command` as one line to the learner's stdin; a broken pipe closes it for good.
async fn write_command(stdin: &mut Option<ChildStdin>, command: &LearnerCommand) {
    if let Some(pipe) = stdin.as_mut() {
        let line = format!("{}\n", serde_json::to_string(command).expect("a command should serialise"));
        if pipe.write_all(line.as_bytes()).await.is_err() || pipe.flush().await.is_err() {
            *stdin = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_runs_events_keep_the_first_and_the_newest() {
        let mut events = Vec::new();
        for n in 0..MAX_EVENTS + 10 {
            push_event(&mut events, n.to_string());
        }
        assert_eq!(events.len(), MAX_EVENTS);
        assert_eq!(events[0], "0");
        assert_eq!(events[1], "11");
        assert_eq!(events.last().unwrap(), &(MAX_EVENTS + 9).to_string());
    }
}
