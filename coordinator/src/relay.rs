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

/// Payload bytes in flight to the relay thread, over all of a run's hosts: what the queue
/// may hold however large its batches are.
pub const RELAY_QUEUE_BYTES: usize = 256 << 20;
/// One host's share of [`RELAY_QUEUE_BYTES`]: a host whose batches wait for the relay
/// waits within its share, and the others' batches still find room.
pub const HOST_QUEUE_BYTES: usize = 64 << 20;
/// The least room a batch takes, so the queue's count of batches is bounded too (at most
/// 4096 in all, 1024 of one host).
pub const MIN_BATCH_ROOM: usize = 64 << 10;

/// A batch's room in the queue: within the run's bytes and within its host's share.
pub(crate) type Room = (tokio::sync::OwnedSemaphorePermit, tokio::sync::OwnedSemaphorePermit);
/// A batch on its way to the relay thread, holding its room in the queue.
pub(crate) type Batch = (Room, Vec<(SegmentHeader, Vec<u8>)>);

/// Room for a batch of `bytes` of payload from the host whose share is `own`: first
/// within that share, then within the run's `run` room; `None` where either is not free
/// within `wait` (the host's stream goes on; the batch is dropped and counted).
pub(crate) async fn room_for(
    run: &Arc<tokio::sync::Semaphore>,
    own: &Arc<tokio::sync::Semaphore>,
    bytes: usize,
    wait: Duration,
) -> Option<Room> {
    let permits = bytes.clamp(MIN_BATCH_ROOM, HOST_QUEUE_BYTES) as u32;
    tokio::time::timeout(wait, async {
        let own = own.clone().acquire_many_owned(permits).await.ok()?;
        let run = run.clone().acquire_many_owned(permits).await.ok()?;
        Some((run, own))
    })
    .await
    .ok()
    .flatten()
}
/// The iceoryx2 node of a run's relay.
pub const RELAY_NODE: &str = "praxis-relay";

/// The learner side of a run's host relay: a thread that owns an iceoryx2 publisher on
/// the run's rollout service (one more publisher, as an actor is) and a subscriber of its
/// weights service.
pub struct Relay {
    pub(crate) frames: mpsc::UnboundedSender<Batch>,
    /// Room for [`RELAY_QUEUE_BYTES`] of payload in the queue.
    pub(crate) room: Arc<tokio::sync::Semaphore>,
    pub(crate) weights: watch::Receiver<Option<Arc<RelayedWeights>>>,
    stop: Arc<AtomicBool>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl Relay {
    pub(crate) fn start(config: &RunConfig) -> Result<Arc<Self>, String> {
        // Unbounded in count: the room each batch holds bounds it.
        let (frames, frames_rx) = mpsc::unbounded_channel();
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
    mut frames: mpsc::UnboundedReceiver<Batch>,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A host that fills its share of the queue waits alone: another host's batch still
    /// finds room at once, and the run's room bounds every host together.
    #[tokio::test]
    async fn a_host_that_fills_its_share_of_the_queue_waits_alone() {
        let run = Arc::new(tokio::sync::Semaphore::new(RELAY_QUEUE_BYTES));
        let shares: Vec<_> = (0..5).map(|_| Arc::new(tokio::sync::Semaphore::new(HOST_QUEUE_BYTES))).collect();
        let short = Duration::from_millis(20);
        let held = room_for(&run, &shares[0], HOST_QUEUE_BYTES, short).await.expect("a whole share");
        assert!(room_for(&run, &shares[0], 1, short).await.is_none(), "host 0 waits within its share");
        let other = room_for(&run, &shares[1], 1 << 20, short).await.expect("host 1 is not held up");
        drop(held);
        assert!(room_for(&run, &shares[0], 1, short).await.is_some(), "its room came back");
        drop(other);
        // Four whole shares take the run's room: a fifth host waits for it.
        let full: Vec<_> = whole_shares(&run, &shares[..4]).await;
        assert!(room_for(&run, &shares[4], 1, short).await.is_none(), "the run's room bounds all hosts");
        drop(full);
        assert_eq!(run.available_permits(), RELAY_QUEUE_BYTES);
    }

    async fn whole_shares(run: &Arc<tokio::sync::Semaphore>, shares: &[Arc<tokio::sync::Semaphore>]) -> Vec<Room> {
        let mut rooms = Vec::new();
        for share in shares {
            rooms.push(room_for(run, share, HOST_QUEUE_BYTES, Duration::from_millis(20)).await.expect("a share"));
        }
        rooms
    }
}
