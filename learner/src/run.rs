//! The learner process: creates the run's services, then for every epoch publishes the
//! frozen weights, collects the epoch's segments, updates, checkpoints and reports.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use burn::tensor::Device;
use praxis_proto::config::{RunConfig, TaskInfo};
use praxis_proto::frame::{Expect, SegmentLayout};
use praxis_proto::metrics::MetricsCsv;
use praxis_proto::report::{EpochReport, LearnerCommand, LearnerReport};
use praxis_proto::weights;
use thiserror::Error;
use tracing::{info, warn};

use crate::algo::{self, Algorithm};
use crate::checkpoint;
use crate::nets;
use crate::rng::Rng;
use crate::signals;
use crate::transport::{Patience, Poll, Transport};

/// The checkpoint's record of the episodes in progress (`EpisodeTracker::to_json`).
const EPISODES_FILE: &str = "episodes.json";

/// Random-stream role of the learner's minibatch shuffling.
const SHUFFLE_STREAM: u64 = 0x5348_5546;

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error("config: {0}")]
    Config(String),
    #[error("iceoryx2: {0}")]
    Ipc(#[from] crate::error::TransportError),
    #[error(transparent)]
    Algo(#[from] crate::error::AlgoError),
    #[error("network: {0}")]
    Net(#[from] nets::NetError),
    #[error("io on {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("no live actor is left to collect epoch {0}")]
    NoActors(u32),
    #[error("stopped by request")]
    Stopped,
    /// The epoch's update made a loss or a weight NaN or infinite: it is discarded, nothing
    /// of it is published or checkpointed, and the last checkpoint stays the run's.
    #[error(
        "epoch {epoch}'s update made {quantity} non-finite ({value}): the update is discarded and the run stops at the last checkpoint"
    )]
    NonFinite { epoch: u32, quantity: String, value: f64 },
}

/// The non-finite-update test's fault: with `PRAXIS_FAULT_POISON_REWARDS_AT_EPOCH=N` every
/// reward of epoch N is made 3e38 after collection (past what the frame checks let in), so
/// the update itself turns non-finite.
fn poison_rewards_fault(epoch: u32, segments: &mut [praxis_proto::frame::Segment]) {
    if std::env::var("PRAXIS_FAULT_POISON_REWARDS_AT_EPOCH").ok().and_then(|v| v.parse::<u32>().ok()) == Some(epoch) {
        segments.iter_mut().flat_map(|s| s.rewards.iter_mut()).for_each(|r| *r = 3e38);
    }
}

/// The first of an epoch's losses (a scalar named `…_loss`) that is not finite.
pub fn non_finite_loss(scalars: &BTreeMap<String, f64>) -> Option<(&str, f64)> {
    scalars.iter().find(|(name, value)| name.ends_with("_loss") && !value.is_finite()).map(|(name, &value)| (name.as_str(), value))
}

/// Writes a report line to stdout, where the coordinator reads it.
fn report(report: &LearnerReport) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{}", report.to_line());
    let _ = out.flush();
}

/// Commands from the coordinator arrive on stdin, read by a thread of their own.
fn spawn_command_reader() -> mpsc::Receiver<LearnerCommand> {
    let (sender, receiver) = mpsc::channel();
    std::thread::Builder::new()
        .name("learner-stdin".into())
        .spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                match serde_json::from_str::<LearnerCommand>(&line) {
                    Ok(command) => {
                        if sender.send(command).is_err() {
                            break;
                        }
                    }
                    Err(e) => warn!(line, error = %e, "ignoring a malformed command line"),
                }
            }
        })
        .expect("the stdin reader thread should start");
    receiver
}

/// The actor fleet as the coordinator's commands leave it.
struct Fleet {
    commands: mpsc::Receiver<LearnerCommand>,
    /// Actors whose segments count and whose markers the epoch waits for.
    live: BTreeSet<u32>,
    /// Actors reported gone and not restarted (not waited for, even after a scale).
    dead: BTreeSet<u32>,
    /// Dead actors the coordinator will not restart.
    abandoned: BTreeSet<u32>,
    /// A fleet size to apply at the next epoch boundary.
    pending_scale: Option<u32>,
    /// (actor id, incarnation) of processes that took an id over, for the transport.
    floors: Vec<(u32, u64)>,
    stop_requested: bool,
}

impl Fleet {
    /// Whether a dead actor of the fleet `0..actors` is being restarted.
    fn restarting(&self, actors: u32) -> bool {
        self.dead.iter().any(|a| *a < actors && !self.abandoned.contains(a))
    }

    /// Applies every command that arrived; `actors` is the run's fleet size, `limit` the
    /// most a scale may set.
    fn handle_commands(&mut self, tracker: &mut crate::trajectory::EpisodeTracker, actors: u32, limit: u32) {
        while let Ok(command) = self.commands.try_recv() {
            match command {
                LearnerCommand::ActorExited { actor_id, reason } => {
                    warn!(actor_id, reason, "actor exited; not waiting for its marker");
                    self.live.remove(&actor_id);
                    self.dead.insert(actor_id);
                    tracker.forget_actor(actor_id);
                }
                LearnerCommand::ActorStarted { actor_id, incarnation } if actor_id < actors => {
                    info!(actor_id, incarnation, "actor restarted; waiting for its marker again");
                    self.dead.remove(&actor_id);
                    self.abandoned.remove(&actor_id);
                    self.live.insert(actor_id);
                    self.floors.push((actor_id, u64::from(incarnation)));
                }
                LearnerCommand::ActorStarted { actor_id, .. } => warn!(actor_id, "ignoring a restart of an actor id beyond the run's"),
                LearnerCommand::ActorAbandoned { actor_id } => {
                    warn!(actor_id, "actor abandoned by the coordinator");
                    self.abandoned.insert(actor_id);
                }
                LearnerCommand::Scale { actors } if (1..=limit).contains(&actors) => {
                    info!(actors, "scaling the fleet at the next epoch boundary");
                    self.pending_scale = Some(actors);
                }
                LearnerCommand::Scale { actors } => warn!(actors, limit, "ignoring a scale beyond the run's limit"),
                LearnerCommand::Stop => self.stop_requested = true,
            }
        }
    }
}

/// Draws the deterministic episode of the checkpoint in a folder (the run's config, the
/// folder, a seed, the frame count) as a PNG: `(bytes, width, height)`. The learner writes
/// it to TensorBoard; the drawing is the actor crate's, passed in by the CLI, so the
/// learner does not depend on the actor.
pub type CheckpointRenderer = fn(&RunConfig, &Path, u64, usize) -> Result<(Vec<u8>, usize, usize), String>;

/// The learner's state across epochs.
pub struct Learner {
    config: RunConfig,
    task: TaskInfo,
    /// The run's algorithm: its networks, update and checkpoint records.
    algo: Box<dyn Algorithm>,
    rng: Rng,
    fleet: Fleet,
    tracker: crate::trajectory::EpisodeTracker,
    total_env_steps: u64,
    /// The first epoch this process runs (after a resume: the checkpoint's + 1).
    start_epoch: u32,
    /// What the epoch loop spent on the previous checkpoint: its state taken in memory,
    /// and any wait for the one before it to be on disk.
    last_checkpoint_s: f64,
    /// How long the previous checkpoint's writing took, beside the next collection.
    last_checkpoint_write_s: f64,
    /// The checkpoint being written while the actors collect.
    writing: Option<checkpoint::Pending>,
    /// The checkpoint written or resumed from last, whose shared files the next one links.
    previous_checkpoint: Option<std::path::PathBuf>,
    /// The last epoch's collection time (the learner's patience with a stalled actor grows with it).
    last_collect_s: f64,
    /// What a resume passed over, for the Ready report.
    resume_notes: Vec<String>,
    metrics: MetricsCsv,
    events: Option<crate::tensorboard::EventWriter>,
    /// Draws a checkpoint's episode for TensorBoard's images, where one is given.
    renderer: Option<CheckpointRenderer>,
    transport: Transport,
}

impl Learner {
    /// Builds the run's algorithm and creates the run's services, sized for its fleet
    /// and its weight blob.
    pub fn new(config: RunConfig) -> Result<Self, LearnerError> {
        let task = config.task_info();
        let device = Device::flex().autodiff();
        let seeded = praxis_policy::nets::seed(&device, config.seed);
        let algo = algo::build(&config, &device)?;
        drop(seeded);
        let blob_estimate = algo.sections(0)?.iter().map(|(_, b)| b.len() + 64).sum::<usize>() + 4096;
        let transport = Transport::open(&config, blob_estimate)?;
        let metrics = MetricsCsv::new(config.run_dir.join("metrics.csv"));
        Ok(Self {
            task,
            algo,
            rng: Rng::stream(config.seed, SHUFFLE_STREAM, 0),
            fleet: Fleet {
                commands: spawn_command_reader(),
                live: (0..config.actors).collect(),
                dead: BTreeSet::new(),
                abandoned: BTreeSet::new(),
                pending_scale: None,
                floors: Vec::new(),
                stop_requested: false,
            },
            tracker: Default::default(),
            total_env_steps: 0,
            start_epoch: 1,
            last_checkpoint_s: 0.0,
            last_checkpoint_write_s: 0.0,
            writing: None,
            previous_checkpoint: None,
            last_collect_s: 0.0,
            resume_notes: Vec::new(),
            metrics,
            events: None,
            renderer: None,
            transport,
            config,
        })
    }

    /// Continues from the run directory's latest checkpoint: networks, optimizers,
    /// normalisation statistics, RNG state, step and epoch counters; metrics.csv keeps
    /// its rows up to the checkpoint's epoch.
    pub fn restore(&mut self) -> Result<u32, LearnerError> {
        let run_dir = self.config.run_dir.clone();
        let io = |path: PathBuf| move |source| LearnerError::Io { path, source };
        // The newest checkpoint that verifies against its manifest; newer ones that do not
        // (a corrupt or truncated file) are passed over, and the Ready report says so.
        let (dir, notes) = checkpoint::resumable(&run_dir).map_err(io(run_dir.join("checkpoints")))?;
        for note in &notes {
            warn!(note, "checkpoint passed over");
        }
        self.resume_notes = notes.iter().map(|n| format!("checkpoint passed over: {n}; resuming from {}", dir.display())).collect();
        let state = checkpoint::read_state(&dir).map_err(io(dir.join("state.json")))?;
        if state.epoch >= self.config.epochs {
            return Err(LearnerError::Config(format!(
                "the checkpoint is of epoch {}, the run has {} epochs: nothing to resume",
                state.epoch, self.config.epochs
            )));
        }
        self.algo.restore(&dir)?;
        self.previous_checkpoint = Some(dir.clone());
        // The episodes in progress at the checkpoint, which the resumed actors continue (a
        // checkpoint without them, from before they were kept: episodes start afresh).
        let episodes = dir.join(EPISODES_FILE);
        match std::fs::read(&episodes) {
            Ok(bytes) => self.tracker = crate::trajectory::EpisodeTracker::from_json(&bytes, self.config.actors, &episodes)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(LearnerError::Io { path: episodes, source }),
        }
        self.rng = Rng::new(state.rng_state);
        self.total_env_steps = state.total_env_steps;
        self.start_epoch = state.epoch + 1;
        self.metrics = MetricsCsv::resume(run_dir.join("metrics.csv"), state.epoch).map_err(io(run_dir.join("metrics.csv")))?;
        info!(epoch = state.epoch, total_env_steps = state.total_env_steps, "resumed from {}", dir.display());
        Ok(state.epoch)
    }

    /// The weight blob of the current networks and statistics: what the actors run next,
    /// and what the epoch's checkpoint keeps as its `policy.blob`.
    fn blob(&self) -> Result<Vec<u8>, LearnerError> {
        let sections = self.algo.sections(self.total_env_steps)?;
        let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
        Ok(weights::encode_blob(&refs))
    }

    /// Publishes `blob` as version `policy_version` (FINAL: the run is over).
    fn publish(&mut self, policy_version: u64, flags: u16, blob: &[u8]) -> Result<(), LearnerError> {
        Ok(self.transport.publish(policy_version, self.config.quota_env_steps(), flags, blob)?)
    }

    fn handle_commands(&mut self) {
        self.fleet.handle_commands(&mut self.tracker, self.config.actors, self.config.fleet_limit());
    }

    /// Receives the epoch's frames until every live actor has sent its marker for
    /// `policy_version`, handling the coordinator's commands meanwhile.
    fn collect(&mut self, epoch: u32, policy_version: u64) -> Result<crate::transport::Collected, LearnerError> {
        let layout = SegmentLayout { obs_dim: self.task.obs_dim, act_dim: self.task.act_dim, aux_dim: self.algo.aux_dim() };
        let expect = Expect {
            run_tag: praxis_proto::ids::run_tag(&self.config.run_id),
            layout,
            max_steps: self.config.segment_steps as usize,
            max_actors: self.config.fleet_limit(),
            max_state_bytes: self.config.actor_state_shape().max_bytes(),
            bounds: self.config.frame_bounds(layout),
        };
        let (steady, first_frame) = self.config.patience(self.last_collect_s);
        let patience = Patience { steady, first_frame };
        let fleet = std::cell::RefCell::new(&mut self.fleet);
        let tracker = std::cell::RefCell::new(&mut self.tracker);
        let (actors, limit) = (self.config.actors, self.config.fleet_limit());
        let live = fleet.borrow().live.clone();
        // Processes that took an id over between two epochs: nothing older counts.
        for (actor, incarnation) in std::mem::take(&mut fleet.borrow_mut().floors) {
            self.transport.raise_floor(actor, incarnation, None);
        }
        let slack = u64::from(self.config.envs_per_actor) * u64::from(self.config.segment_steps);
        self.transport.set_actor_step_cap(self.config.quota_env_steps() + slack);
        let collected = self.transport.collect(
            &expect,
            policy_version,
            live,
            patience,
            &mut || {
                let mut fleet = fleet.borrow_mut();
                fleet.handle_commands(&mut tracker.borrow_mut(), actors, limit);
                if fleet.stop_requested || signals::terminate_requested() {
                    Poll::Stop
                } else {
                    Poll::Continue {
                        live: fleet.live.clone(),
                        restarting: fleet.restarting(actors),
                        floors: std::mem::take(&mut fleet.floors),
                    }
                }
            },
            &mut |actor_id, waited| {
                // As for a dead actor: not waited for, its episodes in progress forgotten;
                // the coordinator kills the process and restarts the actor.
                let mut fleet = fleet.borrow_mut();
                fleet.live.remove(&actor_id);
                fleet.dead.insert(actor_id);
                tracker.borrow_mut().forget_actor(actor_id);
                report(&LearnerReport::Stalled { actor_id, policy_version, waited_s: waited.as_secs_f64() });
            },
        );
        let Some(collected) = collected? else { return Err(LearnerError::Stopped) };
        if collected.segments.is_empty() && self.fleet.live.is_empty() {
            return Err(LearnerError::NoActors(epoch));
        }
        Ok(collected)
    }

    /// Runs every epoch; returns the number finished. An epoch: collect, update, the
    /// metrics row, the checkpoint taken (written beside the next collection, the epoch's
    /// report after it), its TensorBoard image, a pending scale, publish.
    pub fn run(&mut self) -> Result<u32, LearnerError> {
        self.open_events()?;
        let mut last_row_at = Instant::now();
        let mut policy_version = u64::from(self.start_epoch);
        let blob = self.blob()?;
        self.publish(policy_version, 0, &blob)?;
        report(&LearnerReport::Ready { policy_version, notes: std::mem::take(&mut self.resume_notes) });
        info!(run_id = self.config.run_id, actors = self.config.actors, "learner ready");
        let mut finished = self.start_epoch - 1;
        for epoch in self.start_epoch..=self.config.epochs {
            let epoch_started = Instant::now();
            let mut collected = match self.collect(epoch, policy_version) {
                Ok(collected) => collected,
                Err(LearnerError::Stopped) => break,
                Err(e) => return Err(e),
            };
            let (epoch_report, histograms) = self.update(epoch, policy_version, &mut collected, epoch_started, &mut last_row_at);
            // A non-finite loss or weight ends the run before the epoch leaves a trace: no
            // row, no checkpoint, no published weights.
            if let Some((quantity, value)) = non_finite_loss(&epoch_report.scalars) {
                return Err(LearnerError::NonFinite { epoch, quantity: quantity.to_string(), value });
            }
            let blob = self.blob().map_err(|e| match e {
                LearnerError::Net(nets::NetError::NonFinite { param, value }) => {
                    LearnerError::NonFinite { epoch, quantity: format!("the weight {param}"), value: f64::from(value) }
                }
                e => e,
            })?;
            self.write_row(&epoch_report, &histograms)?;
            info!(epoch, success_rate = epoch_report.success_rate, env_steps = epoch_report.env_steps, "epoch finished");
            self.checkpoint(epoch, policy_version, &collected, epoch_report, &blob)?;
            self.draw_checkpoint(epoch)?;
            finished = epoch;
            policy_version += 1;
            self.handle_commands();
            self.apply_pending_scale(policy_version);
            let flags = if epoch == self.config.epochs { weights::FINAL } else { 0 };
            self.publish(policy_version, flags, &blob)?;
        }
        // The last checkpoint is on disk before the learner reports the run finished.
        self.settle_checkpoint()?;
        if finished < self.config.epochs {
            let blob = self.blob()?;
            self.publish(policy_version + 1, weights::FINAL, &blob)?;
        }
        // Give late actors a moment to read the final frame before the service goes.
        self.transport.linger(Duration::from_millis(200));
        Ok(finished)
    }

    /// Creates the run folder and its TensorBoard event file.
    fn open_events(&mut self) -> Result<(), LearnerError> {
        let io = |source| LearnerError::Io { path: self.config.run_dir.clone(), source };
        std::fs::create_dir_all(&self.config.run_dir).map_err(io)?;
        self.events = Some(crate::tensorboard::EventWriter::create(&self.config.run_dir).map_err(io)?);
        Ok(())
    }

    /// The algorithm's update on the epoch's segments (taken from `collected`), and the
    /// epoch's report with every scalar of its metrics row and its histograms.
    fn update(
        &mut self,
        epoch: u32,
        policy_version: u64,
        collected: &mut crate::transport::Collected,
        epoch_started: Instant,
        last_row_at: &mut Instant,
    ) -> (EpochReport, BTreeMap<String, Vec<f64>>) {
        // What the batch holds of another version than the epoch's: none, by the
        // transport's filter; counted here, on what the update gets, as a check.
        let wrong_version = collected.segments.iter().filter(|s| s.policy_version != policy_version).count();
        poison_rewards_fault(epoch, &mut collected.segments);
        let update_started = Instant::now();
        let env_steps = collected.env_steps;
        let algo::EpochUpdate { mut scalars, episodes, histograms } =
            self.algo.update(std::mem::take(&mut collected.segments), &mut self.tracker, &mut self.rng);
        let update_s = update_started.elapsed().as_secs_f64();
        self.total_env_steps += env_steps;

        scalars.insert("charts/success_rate".into(), episodes.success_rate());
        scalars.insert("charts/episodic_return".into(), episodes.mean_return());
        scalars.insert("charts/episode_length".into(), episodes.mean_length());
        scalars.insert("charts/sps".into(), env_steps as f64 / collected.seconds.max(1e-9));
        scalars.insert("charts/total_env_steps".into(), self.total_env_steps as f64);
        scalars.insert("wire/segments_accepted".into(), collected.segments_accepted as f64);
        scalars.insert("wire/rejected_stale".into(), collected.rejected_stale as f64);
        scalars.insert("wire/rejected_malformed".into(), collected.rejected_malformed as f64);
        scalars.insert("wire/wrong_version_accepted".into(), wrong_version as f64);
        scalars.insert("actors/live".into(), self.fleet.live.len() as f64);
        scalars.insert("actors/stalled".into(), collected.stalled.len() as f64);
        self.last_collect_s = collected.seconds;
        scalars.insert("time/collect_s".into(), collected.seconds);
        scalars.insert("time/update_s".into(), update_s);
        // The share of the epoch the actors wait: from each live actor's marker to this
        // row (the update; the checkpoint after the row is `time/prev_checkpoint_s`).
        let epoch_s = epoch_started.elapsed().as_secs_f64().max(1e-9);
        let waits: Vec<f64> = self
            .fleet
            .live
            .iter()
            .filter_map(|a| collected.marker_s.get(a))
            .map(|&at| ((epoch_s - at) / epoch_s).clamp(0.0, 1.0))
            .collect();
        if !waits.is_empty() {
            scalars.insert("time/actor_idle_frac".into(), waits.iter().sum::<f64>() / waits.len() as f64);
        }
        // End to end: env steps over the whole cycle since the previous row (collection,
        // update, the previous checkpoint and publish), not collection alone.
        scalars.insert("charts/sps_train".into(), env_steps as f64 / last_row_at.elapsed().as_secs_f64().max(1e-9));
        *last_row_at = Instant::now();
        // The checkpoint is taken after the metrics row (it is the commit point a resume
        // starts from), so these are the previous epoch's: what it held the epoch loop,
        // and its writing, which ran beside this epoch's collection.
        scalars.insert("time/prev_checkpoint_s".into(), self.last_checkpoint_s);
        scalars.insert("time/prev_checkpoint_write_s".into(), self.last_checkpoint_write_s);
        let epoch_report = EpochReport {
            epoch,
            policy_version,
            env_steps,
            actor_reported_steps: collected.markers.iter().filter(|(a, _)| self.fleet.live.contains(a)).map(|(_, m)| m.env_steps).sum(),
            total_env_steps: self.total_env_steps,
            segments_accepted: collected.segments_accepted,
            rejected_stale: collected.rejected_stale,
            rejected_malformed: collected.rejected_malformed,
            episodes: episodes.episodes,
            success_rate: episodes.success_rate(),
            episodic_return: episodes.mean_return(),
            episode_length: episodes.mean_length(),
            contributing_actors: collected.contributing.iter().copied().collect(),
            scalars,
        };
        (epoch_report, histograms)
    }

    /// The epoch's row of metrics.csv and its TensorBoard scalars and histograms.
    fn write_row(&mut self, epoch_report: &EpochReport, histograms: &BTreeMap<String, Vec<f64>>) -> Result<(), LearnerError> {
        self.metrics.append(epoch_report).map_err(|source| LearnerError::Io { path: self.config.run_dir.join("metrics.csv"), source })?;
        if let Some(events) = self.events.as_mut() {
            let step = epoch_report.total_env_steps as i64;
            events
                .scalars(step, epoch_report.scalars.iter().map(|(tag, value)| (tag.as_str(), *value)))
                .and_then(|()| events.histograms(step, histograms.iter().map(|(tag, values)| (tag.as_str(), values.as_slice()))))
                .map_err(|source| LearnerError::Io { path: events.path.clone(), source })?;
        }
        Ok(())
    }

    /// Waits until the checkpoint being written, if any, is on disk (its error is the run's).
    fn settle_checkpoint(&mut self) -> Result<(), LearnerError> {
        if let Some(pending) = self.writing.take() {
            let io = |source| LearnerError::Io { path: self.config.run_dir.join("checkpoints"), source };
            self.last_checkpoint_write_s = pending.wait().map_err(io)?;
        }
        Ok(())
    }

    /// Takes the epoch's checkpoint in memory and starts writing it (then pruning the old
    /// ones) beside the next epoch's collection, once the previous one is on disk; `blob` is
    /// the weights it holds, which the actors run next. The epoch's report goes to the
    /// coordinator once the checkpoint is on disk: a reported epoch is one a resume starts
    /// from, as when the writing held the epoch loop.
    fn checkpoint(
        &mut self,
        epoch: u32,
        policy_version: u64,
        collected: &crate::transport::Collected,
        epoch_report: EpochReport,
        blob: &[u8],
    ) -> Result<(), LearnerError> {
        let checkpoint_started = Instant::now();
        self.settle_checkpoint()?;
        let state = checkpoint::State { epoch, policy_version, total_env_steps: self.total_env_steps, rng_state: self.rng.state() };
        // The algorithm's records, the episodes in progress and the state of every live
        // actor: what a resume needs to go on as this run would.
        let mut records = self.algo.records()?;
        records.push((EPISODES_FILE.into(), self.tracker.to_json()));
        for (&actor_id, state) in &collected.states {
            if self.fleet.live.contains(&actor_id) && !state.is_empty() {
                records.push((praxis_proto::actor_state::file_name(actor_id), state.clone()));
            }
        }
        let io = |source| LearnerError::Io { path: self.config.run_dir.join("checkpoints"), source };
        let written = move || report(&LearnerReport::Epoch(epoch_report));
        let shared = self.algo.shared_records();
        let previous = self.previous_checkpoint.replace(checkpoint::dir(&self.config.run_dir, epoch));
        let contents = checkpoint::Contents { records, shared, state, policy_blob: blob.to_vec() };
        let pending =
            checkpoint::Pending::start(&self.config.run_dir, contents, previous, self.config.keep_checkpoints, written).map_err(io)?;
        self.writing = Some(pending);
        self.last_checkpoint_s = checkpoint_started.elapsed().as_secs_f64();
        Ok(())
    }

    /// Every `tensorboard_images` epochs: the episode the checkpoint just written acts, as
    /// TensorBoard's image (a failure to draw it is logged, not fatal).
    fn draw_checkpoint(&mut self, epoch: u32) -> Result<(), LearnerError> {
        let every = self.config.tensorboard_images;
        if every == 0 || !epoch.is_multiple_of(every) {
            return Ok(());
        }
        if self.events.is_none() {
            return Ok(());
        }
        // The episode is drawn from the checkpoint on disk.
        self.settle_checkpoint()?;
        let Some(events) = self.events.as_mut() else { return Ok(()) };
        let dir = checkpoint::dir(&self.config.run_dir, epoch);
        let drawn = match self.renderer {
            Some(render) => render(&self.config, &dir, self.config.seed, 8),
            None => Err("this learner was started without a renderer".into()),
        };
        match drawn {
            Ok((png, width, height)) => events
                .image(self.total_env_steps as i64, "render/episode", png, width, height)
                .map_err(|source| LearnerError::Io { path: events.path.clone(), source }),
            Err(e) => {
                warn!(epoch, error = %e, "cannot render the checkpoint's episode for TensorBoard");
                Ok(())
            }
        }
    }

    /// At the boundary before `policy_version`: a scale asked for during the epoch. The
    /// next version's quota is split over the new fleet, and only its actors' segments and
    /// markers count from that version on.
    fn apply_pending_scale(&mut self, policy_version: u64) {
        let Some(actors) = self.fleet.pending_scale.take() else { return };
        for gone in actors..self.config.actors {
            self.tracker.forget_actor(gone);
        }
        self.config.actors = actors;
        self.fleet.live = (0..actors).filter(|a| !self.fleet.dead.contains(a)).collect();
        report(&LearnerReport::Scaled { actors, from_version: policy_version });
    }
}

/// Entry point of `praxis learner --run-dir DIR [--resume]`.
pub fn main(run_dir: &Path, resume: bool, renderer: Option<CheckpointRenderer>) -> Result<(), LearnerError> {
    signals::install();
    praxis_policy::flush_denormals();
    let config = RunConfig::load(run_dir).map_err(LearnerError::Config)?;
    let result = Learner::new(config).and_then(|mut learner| {
        learner.renderer = renderer;
        if resume {
            learner.restore()?;
        }
        learner.run()
    });
    match &result {
        Ok(epochs) => report(&LearnerReport::Finished { epochs: *epochs }),
        Err(e) => report(&LearnerReport::Failed { reason: e.to_string() }),
    }
    result.map(|_| ())
}
