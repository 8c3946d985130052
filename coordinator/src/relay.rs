//! A run's host relay on the learner's machine: a thread that republishes the frames the
//! hosts' streams carry into the run's rollout service (one more publisher, as an actor
//! is) and hands each weight version the learner publishes to the host streams.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use iceoryx2::prelude::*;
use praxis_proto::config::RunConfig;
use praxis_proto::frame::SegmentHeader;
use praxis_proto::grpc::RelayedWeights;
use praxis_proto::services;
use tokio::sync::{mpsc, watch};
use tracing::{info, warn};

/// Frame batches in flight from the host streams to the relay thread: the bound that
/// pushes back on the hosts (through their streams' HTTP/2 windows) when it is full.
const RELAY_QUEUE: usize = 64;
/// Payload bytes in flight to the relay thread, over all of a run's hosts: what the queue
/// may hold however large its batches are.
pub const RELAY_QUEUE_BYTES: usize = 256 << 20;

/// A batch on its way to the relay thread, holding its bytes' room in the queue.
pub(crate) type Batch = (tokio::sync::OwnedSemaphorePermit, Vec<(SegmentHeader, Vec<u8>)>);
/// The iceoryx2 node of a run's relay.
pub const RELAY_NODE: &str = "praxis-relay";

/// The learner side of a run's host relay: a thread that owns an iceoryx2 publisher on
/// the run's rollout service (one more publisher, as an actor is) and a subscriber of its
/// weights service.
pub struct Relay {
    pub(crate) frames: mpsc::Sender<Batch>,
    /// Room for [`RELAY_QUEUE_BYTES`] of payload in the queue.
    pub(crate) room: Arc<tokio::sync::Semaphore>,
    pub(crate) weights: watch::Receiver<Option<Arc<RelayedWeights>>>,
    stop: Arc<AtomicBool>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl Relay {
    pub(crate) fn start(config: &RunConfig) -> Result<Arc<Self>, String> {
        let (frames, frames_rx) = mpsc::channel(RELAY_QUEUE);
        let (weights_tx, weights) = watch::channel(None);
        let stop = Arc::new(AtomicBool::new(false));
        let (config, flag) = (config.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("host-relay".into())
            .spawn(move || {
                if let Err(e) = relay_loop(&config, frames_rx, &weights_tx, &flag) {
                    warn!(run_id = config.run_id, error = %e, "the host relay stopped");
                }
            })
            .map_err(|e| format!("spawning the relay thread: {e}"))?;
        let room = Arc::new(tokio::sync::Semaphore::new(RELAY_QUEUE_BYTES));
        Ok(Arc::new(Self { frames, room, weights, stop, thread: Mutex::new(Some(thread)) }))
    }

    /// Whether the thread still relays (a relay that stopped on an error is started anew by
    /// the next host that joins).
    pub fn alive(&self) -> bool {
        self.thread.lock().expect("relay thread lock").as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the thread and waits for it (its iceoryx2 node goes with it).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.lock().expect("relay thread lock").take() {
            let _ = thread.join();
        }
    }
}

fn relay_loop(
    config: &RunConfig,
    mut frames: mpsc::Receiver<Batch>,
    weights_out: &watch::Sender<Option<Arc<RelayedWeights>>>,
    stop: &AtomicBool,
) -> Result<(), String> {
    let node = services::create_node(&config.run_id, &config.instance, Some(RELAY_NODE))?;
    // The learner creates the services; a host can join a moment after the run started.
    let (rollouts, weights) =
        services::open_run_services(&node, &config.run_id, &config.instance, Duration::from_secs(20), || stop.load(Ordering::SeqCst))
            .map_err(|e| match e {
                services::OpenError::Missing(why) => why,
                services::OpenError::Stopped => "stopped before the run's services appeared".to_string(),
            })?;
    let publisher = rollouts
        .publisher_builder()
        .initial_max_slice_len(64 << 10)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .create()
        .map_err(|e| format!("create the relay's rollout publisher: {e:?}"))?;
    let subscriber =
        weights.subscriber_builder().buffer_size(2).create().map_err(|e| format!("create the relay's weights subscriber: {e:?}"))?;
    info!(run_id = config.run_id, "host relay ready");
    let mut version = 0u64;
    while !stop.load(Ordering::SeqCst) {
        let mut busy = false;
        while let Ok((room, batch)) = frames.try_recv() {
            busy = true;
            // Its bytes' room goes back once the batch is published.
            let _room = room;
            for (header, payload) in batch {
                // The host service validated the frame; should shared memory still refuse
                // it, that frame is lost (the learner sees a short epoch), not the relay.
                let sent = publisher.loan_slice_uninit(payload.len()).map_err(|e| format!("loan: {e:?}")).and_then(|mut sample| {
                    *sample.user_header_mut() = header;
                    sample.write_from_slice(&payload).send().map(|_| ()).map_err(|e| format!("send: {e:?}"))
                });
                if let Err(e) = sent {
                    warn!(run_id = config.run_id, actor_id = header.actor_id, error = e, "a relayed frame could not be published");
                }
            }
        }
        let mut newest = None;
        while let Some(sample) = subscriber.receive().map_err(|e| format!("receive weights: {e:?}"))? {
            let header = *sample.user_header();
            if header.policy_version > version {
                version = header.policy_version;
                newest = Some(RelayedWeights { header: header.to_le_bytes().to_vec(), blob: sample.payload().to_vec() });
            }
        }
        if let Some(weights) = newest {
            busy = true;
            weights_out.send_replace(Some(Arc::new(weights)));
        }
        if !busy {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    Ok(())
}
