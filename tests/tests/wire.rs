//! Frames from outside the fleet injected into a live learner: stale versions and
//! malformed frames are counted and dropped, and every epoch still completes correctly.

mod common;

use common::*;
use iceoryx2::prelude::*;
use praxis_proto::frame::{self, MarkerPayload, Segment, SegmentHeader, SegmentLayout};
use praxis_proto::grpc::RunState;
use praxis_proto::ids::run_tag;
use praxis_proto::services;

const LAYOUT: SegmentLayout = SegmentLayout { obs_dim: 12, act_dim: 4, aux_dim: 0 };

fn segment(policy_version: u64) -> Segment {
    Segment {
        policy_version,
        actor_id: 0,
        env_id: 0,
        episode_id: 77,
        segment_index: 0,
        flags: 0,
        obs: vec![0.1; 2 * 12],
        actions: vec![0.0; 2 * 4],
        log_probs: vec![-1.0; 2],
        rewards: vec![0.0; 2],
        aux: Vec::new(),
        next_obs: vec![0.2; 12],
    }
}

/// Publishes the bad frames on the run's rollout service and keeps the publisher alive
/// until `release` fires (a sample of a publisher that is gone may never be read);
/// returns (stale, malformed) sent.
fn inject(run_id: &str, run_dir: &str, release: std::sync::mpsc::Receiver<()>) -> (u64, u64) {
    let run = praxis_proto::config::RunConfig::load(std::path::Path::new(run_dir)).unwrap();
    assert_eq!(run.instance.len(), 8, "the coordinator draws a random service suffix");
    let config = services::iceoryx2_config(run_id, &run.instance).unwrap();
    let node = NodeBuilder::new().config(&config).signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().unwrap();
    let name = ServiceName::new(&services::rollouts_service(run_id, &run.instance)).unwrap();
    let service = node.service_builder(&name).publish_subscribe::<[u8]>().user_header::<SegmentHeader>().open().unwrap();
    let publisher = service.publisher_builder().initial_max_slice_len(4096).create().unwrap();
    let tag = run_tag(run_id);
    let send = |header: SegmentHeader, payload: &[u8]| {
        let mut sample = publisher.loan_slice_uninit(payload.len()).unwrap();
        *sample.user_header_mut() = header;
        sample.write_from_slice(payload).send().unwrap();
    };
    let mut payload = Vec::new();
    let mut frames: Vec<(SegmentHeader, Vec<u8>)> = Vec::new();

    // Stale: well-formed frames of a version that is not the epoch's.
    for version in [0, 999, 1_000_000] {
        let header = frame::encode_segment(&segment(version), tag, LAYOUT, &mut payload);
        frames.push((header, payload.clone()));
    }
    frames.push((frame::marker_header(tag, 1, 0, 999), MarkerPayload { env_steps: 5, segments: 1 }.encode().to_vec()));
    let stale = frames.len() as u64;

    // Malformed: each breaks one rule of the decoder.
    let good = frame::encode_segment(&segment(1), tag, LAYOUT, &mut payload);
    frames.push((SegmentHeader { magic: 0x1234_5678, ..good }, payload.clone()));
    frames.push((SegmentHeader { wire_version: 42, ..good }, payload.clone()));
    frames.push((SegmentHeader { run_tag: tag ^ 1, ..good }, payload.clone()));
    frames.push((SegmentHeader { actor_id: 63, ..good }, payload.clone()));
    frames.push((SegmentHeader { obs_dim: 11, ..good }, payload.clone()));
    frames.push((good, payload[..payload.len() - 4].to_vec()));
    let mut poisoned = payload.clone();
    poisoned[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    frames.push((good, poisoned));
    let malformed = frames.len() as u64 - stale;

    for (header, bytes) in &frames {
        send(*header, bytes);
    }
    let _ = release.recv();
    (stale, malformed)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stale_and_malformed_frames_are_counted_and_dropped() {
    let server = TestServer::start("wire").await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec("wire", 2, 4, 8192)).await;
    let run_id = status.run_id.clone();
    let run_dir = status.run_dir.clone();
    let mut injection = None;
    let (release, released) = std::sync::mpsc::channel();
    let mut released = Some(released);
    let (epochs, status) = watch_to_end(&mut client, &run_id, |epoch| {
        if epoch.epoch == 1 && injection.is_none() {
            let (run_id, run_dir) = (run_id.clone(), run_dir.clone());
            let released = released.take().expect("one injection");
            injection = Some(std::thread::spawn(move || inject(&run_id, &run_dir, released)));
        }
    })
    .await;
    release.send(()).unwrap();
    let (stale, malformed) = injection.expect("the first epoch should trigger the injection").join().unwrap();
    assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
    assert_eq!(epochs.len(), 4);
    assert_eq!(epochs.iter().map(|e| e.rejected_stale).sum::<u64>(), stale, "{epochs:?}");
    assert_eq!(epochs.iter().map(|e| e.rejected_malformed).sum::<u64>(), malformed, "{epochs:?}");
    for epoch in &epochs {
        assert_eq!(epoch.policy_version, u64::from(epoch.epoch));
        assert_eq!(epoch.env_steps, epoch.actor_reported_steps, "epoch {}: only the actors' own steps count", epoch.epoch);
        assert_eq!(epoch.contributing_actors, vec![0, 1]);
    }
    assert_nothing_left(&status);
    server.shutdown().await;
}
