//! The learner process: creates the run's services, then for every epoch publishes the
//! frozen weights, collects the epoch's segments, updates, checkpoints and reports.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::Device;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use praxis_proto::config::{RunConfig, TaskInfo};
use praxis_proto::frame::{self, Expect, Frame, MarkerPayload, Segment, SegmentHeader, SegmentLayout};
use praxis_proto::ids::run_tag;
use praxis_proto::report::{EpochReport, LearnerCommand, LearnerReport};
use praxis_proto::services;
use praxis_proto::weights::{self, WeightsHeader};
use thiserror::Error;
use tracing::{info, warn};

use crate::checkpoint;
use crate::hier::HierLearner;
use crate::math;
use crate::nets::{self, ActorCritic, tensor2, to_vec};
use crate::norm::ObsNormaliser;
use crate::ppo::{self, Batch};
use crate::rng::Rng;
use crate::signals;
use praxis_proto::metrics::MetricsCsv;

/// Random-stream role of the learner's minibatch shuffling.
const SHUFFLE_STREAM: u64 = 0x5348_5546;

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error("config: {0}")]
    Config(String),
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("network: {0}")]
    Net(#[from] nets::NetError),
    #[error("io on {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("no live actor is left to collect epoch {0}")]
    NoActors(u32),
    #[error("stopped by request")]
    Stopped,
}

fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> LearnerError {
    move |e| LearnerError::Ipc(format!("{what}: {e:?}"))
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

/// What one epoch's collection produced.
struct Collected {
    segments: Vec<Segment>,
    markers: BTreeMap<u32, MarkerPayload>,
    env_steps: u64,
    segments_accepted: u64,
    rejected_stale: u64,
    rejected_malformed: u64,
    contributing: BTreeSet<u32>,
    seconds: f64,
}

type Rollouts = services::Rollouts;
type WeightsService = services::Weights;

/// The learner's state across epochs.
pub struct Learner {
    config: RunConfig,
    task: TaskInfo,
    run_tag: u64,
    device: Device,
    /// The flat actor–critic (`ppo`, `ppo_bc`); unused by the skill-based algos.
    model: Option<ActorCritic>,
    optimizer: ModuleOptimizer,
    /// The skill-based algos' networks and updates.
    hier: Option<HierLearner>,
    normaliser: ObsNormaliser,
    rng: Rng,
    live_actors: BTreeSet<u32>,
    tracker: crate::trajectory::EpisodeTracker,
    total_env_steps: u64,
    commands: mpsc::Receiver<LearnerCommand>,
    stop_requested: bool,
    /// The first epoch this process runs (after a resume: the checkpoint's + 1).
    start_epoch: u32,
    /// A fleet size to apply at the next epoch boundary.
    pending_scale: Option<u32>,
    /// Actors reported gone and not restarted (not waited for, even after a scale).
    dead_actors: BTreeSet<u32>,
    last_checkpoint_s: f64,
    metrics: MetricsCsv,
    events: Option<crate::tensorboard::EventWriter>,
    // Ports before services before the node: drop order is declaration order.
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], SegmentHeader>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], WeightsHeader>,
    _rollouts: Rollouts,
    _weights: WeightsService,
    _node: Node<ipc::Service>,
}

/// The flat PPO batch of an epoch's pieces: observations normalised with the epoch's
/// frozen statistics, values from `value` (normalised observations `[n, obs_dim]` → `[n]`),
/// and GAE per piece. A piece that ends in a termination bootstraps with 0; one cut by a
/// time limit, the end of the epoch or a gap bootstraps with V of its `bootstrap_obs`.
/// Returns the batch and the raw (unnormalised) observations, for the statistics update.
pub fn flat_batch(
    pieces: Vec<crate::trajectory::Piece>,
    task: TaskInfo,
    normaliser: &ObsNormaliser,
    value: impl Fn(&[f32]) -> Vec<f32>,
    gamma: f32,
    lambda: f32,
) -> (Batch, Vec<f32>) {
    let mut raw_obs = Vec::new();
    let mut bootstrap_obs = Vec::new();
    for piece in &pieces {
        raw_obs.extend_from_slice(&piece.obs);
        if let Some(obs) = &piece.bootstrap_obs {
            bootstrap_obs.extend_from_slice(obs);
        }
    }
    let mut obs = raw_obs.clone();
    normaliser.apply(&mut obs);
    normaliser.apply(&mut bootstrap_obs);
    let values = value(&obs);
    let bootstrap_values = value(&bootstrap_obs);
    let mut batch = Batch { obs_dim: task.obs_dim, act_dim: task.act_dim, ..Default::default() };
    let (mut offset, mut next_bootstrap) = (0, 0);
    for piece in pieces {
        let steps = piece.steps();
        let piece_values = &values[offset..offset + steps];
        let bootstrap = if piece.bootstrap_obs.is_some() {
            next_bootstrap += 1;
            bootstrap_values[next_bootstrap - 1]
        } else {
            0.0
        };
        let (advantages, returns) = math::gae(&piece.rewards, piece_values, bootstrap, gamma, lambda);
        batch.advantages.extend(advantages);
        batch.returns.extend(returns);
        batch.values.extend_from_slice(piece_values);
        batch.actions.extend(piece.actions);
        batch.log_probs.extend(piece.log_probs);
        offset += steps;
    }
    batch.obs = obs;
    (batch, raw_obs)
}

impl Learner {
    /// Creates the run's services with limits derived from the run and the networks.
    pub fn new(config: RunConfig) -> Result<Self, LearnerError> {
        let task = config.task_info().ok_or_else(|| LearnerError::Config(format!("unknown task {:?}", config.task)))?;
        let node = services::create_node(&config.run_id, Some(services::LEARNER_NODE)).map_err(LearnerError::Ipc)?;
        let (rollouts, weights_service, limits) = services::create_run_services(&node, &config).map_err(LearnerError::Ipc)?;
        let subscriber =
            rollouts.subscriber_builder().buffer_size(limits.subscriber_buffer).create().map_err(ipc("create rollout subscriber"))?;

        let device = Device::flex().autodiff();
        device.seed(config.seed);
        let mut model = ActorCritic::new(task.obs_dim, task.act_dim, config.ppo.hidden as usize, &device);
        let mut normaliser = ObsNormaliser::new(task.obs_dim);
        let hier = if praxis_proto::config::is_hierarchical(&config.algo) {
            Some(HierLearner::new(&config, &device).map_err(LearnerError::Config)?)
        } else {
            None
        };
        if config.algo == "ppo_bc" {
            // Behaviour cloning on the demonstrations, then PPO: start from the BC policy and
            // from the dataset's observation statistics it was trained on.
            let file = praxis_proto::skills::SkillsFile::read(&config.skills).map_err(LearnerError::Config)?;
            let bc = crate::skills::load_bc(&file, &config.task, &device).map_err(LearnerError::Config)?;
            if config.ppo.hidden as usize != crate::skills::BC_HIDDEN {
                return Err(LearnerError::Config(format!(
                    "ppo.hidden = {}: ppo_bc continues a {}-wide BC policy",
                    config.ppo.hidden,
                    crate::skills::BC_HIDDEN
                )));
            }
            model.policy = bc;
            let stats = file.section("obs_norm").map_err(LearnerError::Config)?;
            normaliser =
                ObsNormaliser::from_bytes(stats, task.obs_dim).map_err(|e| LearnerError::Config(format!("skills obs_norm: {e}")))?;
        }
        let blob_estimate = match &hier {
            Some(hier) => hier.sections(0)?.iter().map(|(_, b)| b.len() + 64).sum::<usize>() + 4096,
            None => nets::to_bytes(&model.policy)?.len() + 4096,
        };
        let publisher = weights_service
            .publisher_builder()
            .initial_max_slice_len(blob_estimate)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ipc("create weights publisher"))?;
        let metrics = MetricsCsv::new(config.run_dir.join("metrics.csv"));
        Ok(Self {
            task,
            run_tag: run_tag(&config.run_id),
            device,
            model: Some(model),
            optimizer: AdamConfig::new().with_epsilon(1e-5).init(),
            hier,
            normaliser,
            rng: Rng::stream(config.seed, SHUFFLE_STREAM, 0),
            live_actors: (0..config.actors).collect(),
            tracker: Default::default(),
            total_env_steps: 0,
            commands: spawn_command_reader(),
            stop_requested: false,
            start_epoch: 1,
            pending_scale: None,
            dead_actors: BTreeSet::new(),
            last_checkpoint_s: 0.0,
            metrics,
            events: None,
            subscriber,
            publisher,
            _rollouts: rollouts,
            _weights: weights_service,
            _node: node,
            config,
        })
    }

    /// Continues from the run directory's latest checkpoint: networks, optimizers,
    /// normalisation statistics, RNG state, step and epoch counters; metrics.csv keeps
    /// its rows up to the checkpoint's epoch.
    pub fn restore(&mut self) -> Result<u32, LearnerError> {
        let run_dir = self.config.run_dir.clone();
        let io = |path: PathBuf| move |source| LearnerError::Io { path, source };
        let dir = checkpoint::latest(&run_dir).map_err(io(run_dir.join("checkpoints/latest")))?;
        let state = checkpoint::read_state(&dir).map_err(io(dir.join("state.json")))?;
        if state.epoch >= self.config.epochs {
            return Err(LearnerError::Config(format!(
                "the checkpoint is of epoch {}, the run has {} epochs: nothing to resume",
                state.epoch, self.config.epochs
            )));
        }
        match self.hier.as_mut() {
            Some(hier) => hier.restore(&dir, state.hier_epochs, state.spirl_coef).map_err(LearnerError::Config)?,
            None => {
                let model = self.model.take().expect("the model should be present");
                let model = nets::load_bytes(model, &std::fs::read(dir.join("model.bpk")).map_err(io(dir.join("model.bpk")))?)?;
                self.model = Some(model);
                let optimizer = std::mem::replace(&mut self.optimizer, AdamConfig::new().init());
                self.optimizer = checkpoint::read_optimizer(&dir, "optimizer", optimizer).map_err(io(dir.join("optimizer.bpk")))?;
                if state.obs_norm_mean.len() != self.task.obs_dim {
                    return Err(LearnerError::Config(format!(
                        "state.json: {} normaliser values, the task has {}",
                        state.obs_norm_mean.len(),
                        self.task.obs_dim
                    )));
                }
                self.normaliser =
                    ObsNormaliser { mean: state.obs_norm_mean.clone(), var: state.obs_norm_var.clone(), count: state.obs_norm_count };
            }
        }
        self.rng = Rng::new(state.rng_state);
        self.total_env_steps = state.total_env_steps;
        self.start_epoch = state.epoch + 1;
        self.metrics = MetricsCsv::resume(run_dir.join("metrics.csv"), state.epoch).map_err(io(run_dir.join("metrics.csv")))?;
        info!(epoch = state.epoch, total_env_steps = state.total_env_steps, "resumed from {}", dir.display());
        Ok(state.epoch)
    }

    fn model(&self) -> &ActorCritic {
        self.model.as_ref().expect("the model should be present between updates")
    }

    /// Publishes version `policy_version` (FINAL: the run is over).
    /// The weight blob of the current networks and statistics: what the actors run next,
    /// and what the epoch's checkpoint keeps as its `policy.blob`.
    fn blob(&self) -> Result<Vec<u8>, LearnerError> {
        Ok(match &self.hier {
            Some(hier) => {
                let mut sections = hier.sections(self.total_env_steps)?;
                sections.push(("obs_norm".into(), hier.normaliser().to_bytes()));
                let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
                weights::encode_blob(&refs)
            }
            None => {
                let policy = nets::to_bytes(&self.model().policy)?;
                let norm = self.normaliser.to_bytes();
                weights::encode_blob(&[("policy", &policy), ("obs_norm", &norm)])
            }
        })
    }

    /// Publishes `blob` as version `policy_version` (FINAL: the run is over).
    fn publish(&mut self, policy_version: u64, flags: u16, blob: &[u8]) -> Result<(), LearnerError> {
        let header = weights::weights_header(self.run_tag, policy_version, self.config.quota_env_steps(), flags, blob);
        let mut sample = self.publisher.loan_slice_uninit(blob.len()).map_err(ipc("loan weights sample"))?;
        *sample.user_header_mut() = header;
        sample.write_from_slice(blob).send().map_err(ipc("send weights"))?;
        Ok(())
    }

    fn handle_commands(&mut self) {
        while let Ok(command) = self.commands.try_recv() {
            match command {
                LearnerCommand::ActorExited { actor_id, reason } => {
                    warn!(actor_id, reason, "actor exited; not waiting for its marker");
                    self.live_actors.remove(&actor_id);
                    self.dead_actors.insert(actor_id);
                    self.tracker.forget_actor(actor_id);
                }
                LearnerCommand::ActorStarted { actor_id } if actor_id < self.config.actors => {
                    info!(actor_id, "actor restarted; waiting for its marker again");
                    self.dead_actors.remove(&actor_id);
                    self.live_actors.insert(actor_id);
                }
                LearnerCommand::ActorStarted { actor_id } => warn!(actor_id, "ignoring a restart of an actor id beyond the run's"),
                LearnerCommand::Scale { actors } if (1..=self.config.fleet_limit()).contains(&actors) => {
                    info!(actors, "scaling the fleet at the next epoch boundary");
                    self.pending_scale = Some(actors);
                }
                LearnerCommand::Scale { actors } => {
                    warn!(actors, limit = self.config.fleet_limit(), "ignoring a scale beyond the run's limit")
                }
                LearnerCommand::Stop => self.stop_requested = true,
            }
        }
    }

    /// Receives frames until every live actor has sent its marker for `policy_version`.
    fn collect(&mut self, epoch: u32, policy_version: u64) -> Result<Collected, LearnerError> {
        let started = Instant::now();
        let expect = Expect {
            run_tag: self.run_tag,
            layout: SegmentLayout {
                obs_dim: self.task.obs_dim,
                act_dim: self.task.act_dim,
                aux_dim: self.hier.as_ref().map_or(0, |h| h.aux().dim()),
            },
            max_steps: self.config.segment_steps as usize,
            max_actors: self.config.fleet_limit(),
        };
        let mut collected = Collected {
            segments: Vec::new(),
            markers: BTreeMap::new(),
            env_steps: 0,
            segments_accepted: 0,
            rejected_stale: 0,
            rejected_malformed: 0,
            contributing: BTreeSet::new(),
            seconds: 0.0,
        };
        let mut last_connection_update = Instant::now();
        loop {
            let mut received = false;
            while let Some(sample) = self.subscriber.receive().map_err(ipc("receive segment"))? {
                received = true;
                match frame::decode(sample.user_header(), sample.payload(), &expect) {
                    Err(e) => {
                        collected.rejected_malformed += 1;
                        warn!(error = %e, "dropping a malformed frame");
                    }
                    // Only the current fleet's segments of the current version count: an actor
                    // scaled away may still send a few before it stops.
                    Ok(Frame::Segment(segment))
                        if segment.policy_version == policy_version && self.live_actors.contains(&segment.actor_id) =>
                    {
                        collected.env_steps += segment.steps() as u64;
                        collected.segments_accepted += 1;
                        collected.contributing.insert(segment.actor_id);
                        collected.segments.push(segment);
                    }
                    Ok(Frame::EndOfEpoch { actor_id, policy_version: v, marker }) if v == policy_version => {
                        collected.markers.insert(actor_id, marker);
                    }
                    Ok(_) => collected.rejected_stale += 1,
                }
            }
            self.handle_commands();
            if self.stop_requested || signals::terminate_requested() {
                return Err(LearnerError::Stopped);
            }
            if self.live_actors.iter().all(|a| collected.markers.contains_key(a)) {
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
        if collected.segments.is_empty() && self.live_actors.is_empty() {
            return Err(LearnerError::NoActors(epoch));
        }
        collected.seconds = started.elapsed().as_secs_f64();
        Ok(collected)
    }

    /// Values of normalised observations `[n, obs_dim]`, without building a graph.
    fn values(&self, obs: &[f32]) -> Vec<f32> {
        if obs.is_empty() {
            return Vec::new();
        }
        let inner = self.device.clone().inner();
        let n = obs.len() / self.task.obs_dim;
        to_vec(self.model().valid().value(tensor2(obs.to_vec(), n, self.task.obs_dim, &inner)))
    }

    /// Builds the PPO batch: rebuild trajectories, normalise with the epoch's frozen
    /// statistics, GAE per piece (bootstrapping truncations and epoch cuts).
    fn build_batch(&mut self, segments: Vec<Segment>) -> (Batch, crate::trajectory::EpisodeStats, Vec<f32>) {
        let (pieces, ends) = crate::trajectory::rebuild(segments);
        let stats = self.tracker.add_epoch(&pieces, &ends);
        let (gamma, lambda) = (self.config.ppo.gamma as f32, self.config.ppo.gae_lambda as f32);
        let (batch, raw_obs) = flat_batch(pieces, self.task, &self.normaliser, |obs| self.values(obs), gamma, lambda);
        (batch, stats, raw_obs)
    }

    /// Runs every epoch; returns the number finished.
    pub fn run(&mut self) -> Result<u32, LearnerError> {
        std::fs::create_dir_all(&self.config.run_dir).map_err(|source| LearnerError::Io { path: self.config.run_dir.clone(), source })?;
        self.events = Some(
            crate::tensorboard::EventWriter::create(&self.config.run_dir)
                .map_err(|source| LearnerError::Io { path: self.config.run_dir.clone(), source })?,
        );
        let mut policy_version = u64::from(self.start_epoch);
        let blob = self.blob()?;
        self.publish(policy_version, 0, &blob)?;
        report(&LearnerReport::Ready { policy_version });
        info!(run_id = self.config.run_id, actors = self.config.actors, "learner ready");
        let mut finished = self.start_epoch - 1;
        for epoch in self.start_epoch..=self.config.epochs {
            let collected = match self.collect(epoch, policy_version) {
                Ok(collected) => collected,
                Err(LearnerError::Stopped) => break,
                Err(e) => return Err(e),
            };
            let update_started = Instant::now();
            let env_steps = collected.env_steps;
            let mut scalars = BTreeMap::new();
            let episodes = match self.hier.as_mut() {
                Some(hier) => {
                    let (groups, ends) = crate::trajectory::group(collected.segments);
                    let episodes = self.tracker.add_groups(&groups, &ends);
                    scalars = hier.update(&groups, &mut self.rng).scalars;
                    episodes
                }
                None => {
                    let (batch, episodes, raw_obs) = self.build_batch(collected.segments);
                    let model = self.model.take().expect("the model should be present before the update");
                    let (model, stats) = ppo::update(model, &mut self.optimizer, &batch, &self.config.ppo, &mut self.rng, &self.device);
                    self.model = Some(model);
                    self.normaliser.update(&raw_obs);
                    stats.scalars(&mut scalars);
                    let log_std = to_vec(self.model().policy.log_std.val());
                    scalars.insert("policy/log_std_mean".into(), log_std.iter().map(|&v| f64::from(v)).sum::<f64>() / log_std.len() as f64);
                    episodes
                }
            };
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
            scalars.insert("actors/live".into(), self.live_actors.len() as f64);
            scalars.insert("time/collect_s".into(), collected.seconds);
            scalars.insert("time/update_s".into(), update_s);
            // The checkpoint is written after the metrics row (it is the commit point a resume
            // starts from), so this is the previous epoch's checkpoint time.
            scalars.insert("time/prev_checkpoint_s".into(), self.last_checkpoint_s);
            let epoch_report = EpochReport {
                epoch,
                policy_version,
                env_steps,
                actor_reported_steps: collected
                    .markers
                    .iter()
                    .filter(|(a, _)| self.live_actors.contains(a))
                    .map(|(_, m)| m.env_steps)
                    .sum(),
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
            self.metrics
                .append(&epoch_report)
                .map_err(|source| LearnerError::Io { path: self.config.run_dir.join("metrics.csv"), source })?;
            if let Some(events) = self.events.as_mut() {
                let step = epoch_report.total_env_steps as i64;
                events
                    .scalars(step, epoch_report.scalars.iter().map(|(tag, value)| (tag.as_str(), *value)))
                    .map_err(|source| LearnerError::Io { path: events.path.clone(), source })?;
            }
            let checkpoint_started = Instant::now();
            let state = checkpoint::State {
                epoch,
                policy_version,
                total_env_steps: self.total_env_steps,
                rng_state: self.rng.state(),
                obs_norm_mean: self.normaliser.mean.clone(),
                obs_norm_var: self.normaliser.var.clone(),
                obs_norm_count: self.normaliser.count,
                hier_epochs: self.hier.as_ref().map_or(0, |h| h.progress().0),
                spirl_coef: self.hier.as_ref().map_or(0.0, |h| h.progress().1),
            };
            let blob = self.blob()?;
            let written = match &self.hier {
                Some(hier) => checkpoint::write_records(&self.config.run_dir, &hier.records()?, &state, &blob),
                None => checkpoint::write(&self.config.run_dir, self.model(), &self.optimizer, &state, &blob),
            };
            written.map_err(|source| LearnerError::Io { path: self.config.run_dir.join("checkpoints"), source })?;
            self.last_checkpoint_s = checkpoint_started.elapsed().as_secs_f64();
            info!(epoch, success_rate = epoch_report.success_rate, env_steps, "epoch finished");
            report(&LearnerReport::Epoch(epoch_report));
            finished = epoch;
            policy_version += 1;
            self.handle_commands();
            if let Some(actors) = self.pending_scale.take() {
                // The boundary: the next version's quota is split over the new fleet, and
                // only its actors' segments and markers count from that version on.
                for gone in actors..self.config.actors {
                    self.tracker.forget_actor(gone);
                }
                self.config.actors = actors;
                self.live_actors = (0..actors).filter(|a| !self.dead_actors.contains(a)).collect();
                report(&LearnerReport::Scaled { actors, from_version: policy_version });
            }
            let flags = if epoch == self.config.epochs { weights::FINAL } else { 0 };
            self.publish(policy_version, flags, &blob)?;
        }
        if finished < self.config.epochs {
            let blob = self.blob()?;
            self.publish(policy_version + 1, weights::FINAL, &blob)?;
        }
        // Give late actors a moment to read the final frame before the service goes.
        let deadline = Instant::now() + Duration::from_millis(200);
        while Instant::now() < deadline {
            let _ = self.publisher.update_connections();
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(finished)
    }
}

/// Entry point of `praxis learner --run-dir DIR [--resume]`.
pub fn main(run_dir: &Path, resume: bool) -> Result<(), LearnerError> {
    signals::install();
    let config = RunConfig::load(run_dir).map_err(LearnerError::Config)?;
    let result = Learner::new(config).and_then(|mut learner| {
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

#[cfg(test)]
mod tests {
    use super::*;
    use praxis_proto::frame::{EPOCH_CUT, SUCCESS, TERMINATED};

    /// A segment of `steps` steps of a 2-dimensional task whose observations start at `base`.
    fn segment(env_id: u32, episode_id: u64, steps: usize, flags: u16, base: f32) -> Segment {
        Segment {
            policy_version: 1,
            actor_id: 0,
            env_id,
            episode_id,
            segment_index: 0,
            flags,
            obs: (0..2 * steps).map(|i| base + i as f32 * 0.25).collect(),
            actions: vec![0.5; steps],
            log_probs: vec![-0.7; steps],
            rewards: (0..steps).map(|i| if flags & TERMINATED != 0 && i + 1 == steps { 1.0 } else { 0.0 }).collect(),
            aux: Vec::new(),
            next_obs: vec![base + 3.0, base - 1.0],
        }
    }

    /// Plain GAE: δ_t = r_t + γ V_{t+1} − V_t, A_t = δ_t + γλ A_{t+1}, V_T = `bootstrap`.
    fn reference_gae(rewards: &[f32], values: &[f32], bootstrap: f32, gamma: f32, lambda: f32) -> Vec<f32> {
        let mut advantages = vec![0.0; rewards.len()];
        let mut next = 0.0;
        for t in (0..rewards.len()).rev() {
            let next_value = if t + 1 == rewards.len() { bootstrap } else { values[t + 1] };
            next = rewards[t] + gamma * next_value - values[t] + gamma * lambda * next;
            advantages[t] = next;
        }
        advantages
    }

    #[test]
    fn the_flat_batch_bootstraps_an_epoch_cut_from_its_next_observation_and_a_termination_with_zero() {
        let task = TaskInfo { name: "test", obs_dim: 2, act_dim: 1, max_episode_steps: 10 };
        let normaliser = ObsNormaliser { mean: vec![1.0, 0.0], var: vec![4.0, 1.0], count: 10.0 };
        // Env 0: an episode that succeeds after 3 steps. Env 1: one the epoch cuts after 2.
        let segments = vec![segment(1, 5, 2, EPOCH_CUT, 2.0), segment(0, 4, 3, TERMINATED | SUCCESS, 0.0)];
        let (pieces, _) = crate::trajectory::rebuild(segments.clone());
        let value = |obs: &[f32]| -> Vec<f32> { obs.chunks(2).map(|o| o[0] + 2.0 * o[1] + 0.5).collect() };
        let (gamma, lambda) = (0.9, 0.8);
        let (batch, raw_obs) = flat_batch(pieces, task, &normaliser, value, gamma, lambda);

        // The reference, piece by piece in the rebuilt order (env 0 first).
        let normalised = |obs: &[f32]| {
            let mut out = obs.to_vec();
            normaliser.apply(&mut out);
            out
        };
        let (done, cut) = (&segments[1], &segments[0]);
        let done_values = value(&normalised(&done.obs));
        let cut_values = value(&normalised(&cut.obs));
        let cut_bootstrap = value(&normalised(&cut.next_obs))[0];
        assert!(cut_bootstrap.abs() > 0.1, "the test needs a bootstrap value that is not 0: {cut_bootstrap}");
        let expected: Vec<f32> = reference_gae(&done.rewards, &done_values, 0.0, gamma, lambda)
            .into_iter()
            .chain(reference_gae(&cut.rewards, &cut_values, cut_bootstrap, gamma, lambda))
            .collect();
        assert_eq!(batch.len(), 5);
        assert_eq!(batch.advantages.len(), expected.len());
        for (got, want) in batch.advantages.iter().zip(&expected) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {expected:?}", batch.advantages);
        }
        let values: Vec<f32> = done_values.iter().chain(&cut_values).copied().collect();
        for ((ret, adv), v) in batch.returns.iter().zip(&batch.advantages).zip(&values) {
            assert!((ret - (adv + v)).abs() < 1e-5, "returns are advantages plus values");
        }
        assert_eq!(batch.values, values);
        assert_eq!(raw_obs, [done.obs.clone(), cut.obs.clone()].concat(), "raw observations, for the statistics");
        assert_eq!(batch.obs, normalised(&raw_obs));
        assert_eq!((batch.obs_dim, batch.act_dim), (2, 1));
    }
}
