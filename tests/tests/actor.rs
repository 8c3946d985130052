//! A real actor process against this test in the learner's place: the test creates the
//! run's iceoryx2 services under the learner's node name, publishes weight versions, and
//! reads every frame the actor sends. The actor must step only under the newest version:
//! a repeated (same-version) publication is never loaded, no step is taken between an
//! epoch's marker and the next version, and every action comes from that version's policy.

mod common;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use common::*;
use iceoryx2::port::update_connections::UpdateConnections;
use praxis_learner::math::gaussian_log_prob;
use praxis_learner::nets::{self, GaussianPolicy, InferencePolicy};
use praxis_learner::norm::ObsNormaliser;
use praxis_proto::frame::{self, EPOCH_CUT, Expect, Frame, MarkerPayload, Segment, SegmentLayout};
use praxis_proto::grpc::RunSpec;
use praxis_proto::ids::run_tag;
use praxis_proto::services;
use praxis_proto::weights;

const OBS: usize = 12;
const ACT: usize = 4;
const HIDDEN: usize = 64;

/// A policy of its own (log σ sets it apart from the others), as the weights blob the
/// learner would publish, and the same policy as the actor runs it.
fn policy(seed: u64, log_std: f64) -> (Vec<u8>, InferencePolicy) {
    let device = burn::tensor::Device::flex();
    let _seeded = nets::seed(&device, seed);
    let policy = GaussianPolicy::with_log_std(OBS, ACT, HIDDEN, log_std, &device);
    let bytes = nets::to_bytes(&policy).unwrap();
    let blob = weights::encode_blob(&[("policy", &bytes), ("obs_norm", &ObsNormaliser::new(OBS).to_bytes())]);
    let mut inference = InferencePolicy::new(OBS, ACT, HIDDEN);
    inference.load(&bytes).unwrap();
    (blob, inference)
}

/// Whether every step of `segment` has the log-probability `policy` gives its action.
fn acted_by(segment: &Segment, policy: &InferencePolicy) -> bool {
    let mut obs = segment.obs.clone();
    ObsNormaliser::new(OBS).apply(&mut obs);
    let means = policy.mean(&obs);
    (0..segment.steps()).all(|t| {
        let expected = gaussian_log_prob(&segment.actions[t * ACT..(t + 1) * ACT], &means[t * ACT..(t + 1) * ACT], policy.log_std());
        (f64::from(segment.log_probs[t]) - expected).abs() < 1e-3 * expected.abs().max(1.0)
    })
}

/// A child process that a failing test does not leave behind.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn an_actor_steps_only_under_the_newest_weights_and_never_between_versions() {
    let root = std::env::temp_dir().join(format!("praxis-actor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let spec = RunSpec {
        task: "reach".into(),
        algo: "ppo".into(),
        actors: 1,
        envs_per_actor: 4,
        // 30 steps per env: shorter than a reach episode (50), so every env is mid-episode
        // at the end of the epoch.
        steps_per_epoch: 120,
        seed: Some(3),
        run_id: format!("actor-{}", std::process::id()),
        run_dir: "run".into(),
        ..Default::default()
    };
    let mut config = praxis_coordinator::spec::resolve(&spec, &root).unwrap();
    config.instance = "a0b1c2d3".into();
    std::fs::create_dir_all(&config.run_dir).unwrap();
    std::fs::write(config.run_dir.join("config.toml"), config.to_toml()).unwrap();
    let quota = config.quota_env_steps();

    // The learner's side of the run, as the learner creates it.
    let node = services::create_node(&config.run_id, &config.instance, Some(services::LEARNER_NODE)).unwrap();
    let (rollouts, weights_service, limits) = services::create_run_services(&node, &config).unwrap();
    let subscriber = rollouts.subscriber_builder().buffer_size(limits.subscriber_buffer).create().unwrap();
    let publisher = weights_service.publisher_builder().initial_max_slice_len(1 << 16).create().unwrap();
    let tag = run_tag(&config.run_id);
    let publish = |version: u64, flags: u16, blob: &[u8]| {
        let header = weights::weights_header(tag, version, quota, flags, blob);
        let mut sample = publisher.loan_slice_uninit(blob.len()).unwrap();
        *sample.user_header_mut() = header;
        sample.write_from_slice(blob).send().unwrap();
    };
    let expect = Expect {
        run_tag: tag,
        max_actors: config.fleet_limit(),
        layout: SegmentLayout { obs_dim: OBS, act_dim: ACT, aux_dim: 0 },
        max_steps: config.segment_steps as usize,
        max_state_bytes: config.actor_state_shape().max_bytes(),
        bounds: config.frame_bounds(SegmentLayout { obs_dim: OBS, act_dim: ACT, aux_dim: 0 }),
    };
    // Frames until the marker of `version`, failing the test if it does not come in time.
    let until_marker = |version: u64| -> (Vec<Segment>, MarkerPayload, Vec<u8>) {
        let deadline = Instant::now() + Duration::from_secs(120);
        let mut segments = Vec::new();
        loop {
            assert!(Instant::now() < deadline, "no marker of version {version} in time");
            let Some(sample) = subscriber.receive().unwrap() else {
                // A subscriber that connects late receives the history (the current
                // weights) once the publisher updates its connections, as the learner does.
                publisher.update_connections().unwrap();
                std::thread::sleep(Duration::from_millis(1));
                continue;
            };
            match frame::decode(sample.user_header(), sample.payload(), &expect).expect("the actor's frames are well formed") {
                Frame::Segment(segment) => segments.push(segment),
                Frame::EndOfEpoch { policy_version, marker, state, .. } => {
                    assert_eq!(policy_version, version, "a marker of another version");
                    return (segments, marker, state);
                }
            }
        }
    };

    let mut actor = KillOnDrop(
        std::process::Command::new(PRAXIS)
            .args(["actor", "--run-dir"])
            .arg(&config.run_dir)
            .args(["--actor-id", "0"])
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let (blob_a, policy_a) = policy(11, -0.5);
    let (blob_b, policy_b) = policy(12, 0.3);
    let (blob_c, policy_c) = policy(13, -1.2);

    publish(1, 0, &blob_a);
    let (first, first_marker, first_state) = until_marker(1);
    // Version 1 again, with other weights: not newer, so never loaded or stepped. Then 2.
    publish(1, 0, &blob_c);
    publish(2, 0, &blob_b);
    let (second, second_marker, _) = until_marker(2);
    publish(3, weights::FINAL, &blob_b);
    let deadline = Instant::now() + Duration::from_secs(60);
    let exit = loop {
        if let Some(status) = actor.0.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the actor did not end on the final weights");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(exit.success(), "the actor ends cleanly on the final weights: {exit:?}");

    for (version, segments, marker, policy) in [(1, &first, first_marker, &policy_a), (2, &second, second_marker, &policy_b)] {
        assert!(!segments.is_empty());
        let steps: usize = segments.iter().map(Segment::steps).sum();
        assert_eq!(marker.env_steps as usize, steps, "version {version}: the marker counts every step sent");
        assert_eq!(marker.segments as usize, segments.len());
        assert!(steps as u64 >= quota && (steps as u64) < quota + 4, "version {version}: {steps} steps for a quota of {quota}");
        for segment in segments {
            assert_eq!(segment.policy_version, version, "every segment between two markers carries the version they bound");
            assert!(acted_by(segment, policy), "version {version}: a segment's actions are not its version's policy's");
            assert!(!acted_by(segment, &policy_c), "a segment was stepped under the repeated version 1");
        }
    }
    // No step between the versions: each env's episode goes on from exactly the
    // observation its epoch cut ended on.
    let cuts: BTreeMap<u32, &Segment> = first.iter().filter(|s| s.flags & EPOCH_CUT != 0).map(|s| (s.env_id, s)).collect();
    assert_eq!(cuts.len(), 4, "every env's open segment is cut at the end of the epoch");
    for (env_id, cut) in cuts {
        let next = second.iter().find(|s| s.env_id == env_id).expect("each env steps under version 2");
        assert_eq!((next.episode_id, next.segment_index), (cut.episode_id, cut.segment_index + 1), "env {env_id}");
        assert_eq!(next.obs[..OBS], cut.next_obs[..], "env {env_id} was stepped between the versions");
    }
    // The state the first marker carried (what a resume from its checkpoint rebuilds) is
    // where every env's next segment starts.
    let state =
        praxis_proto::actor_state::ActorState::decode(&first_state, config.actor_state_shape()).expect("the marker's state decodes");
    assert_eq!(state.envs.len(), 4);
    for (env_id, env) in state.envs.iter().enumerate() {
        let next = second.iter().find(|s| s.env_id == env_id as u32).unwrap();
        assert_eq!((env.episode_id, env.segment_index), (next.episode_id, next.segment_index), "env {env_id}");
        assert_eq!(env.obs[..], next.obs[..OBS], "env {env_id}: the state's observation is the next step's");
        // The episode's actions so far: every step of its segments under version 1 (the
        // env's actions; `ppo` gives the env what it records).
        let episode: Vec<f32> =
            first.iter().filter(|s| s.env_id == env_id as u32 && s.episode_id == env.episode_id).flat_map(|s| s.actions.clone()).collect();
        assert_eq!(env.actions, episode, "env {env_id}: the state holds the episode's actions");
    }
    drop((subscriber, publisher));
    drop((rollouts, weights_service, node));
    // As the coordinator does after a run: nothing of the run's prefix stays in /dev/shm
    // or the iceoryx2 root (iceoryx2 keeps one `*.global_mgmt` file per prefix otherwise).
    praxis_coordinator::cleanup::remove_run_resources(&config.run_id, &config.instance);
    let left = praxis_coordinator::cleanup::leftover_files(&config.run_id, &config.instance);
    assert!(left.is_empty(), "files of the run left: {left:?}");
    let _ = std::fs::remove_dir_all(&root);
}
