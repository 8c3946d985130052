//! The control plane: spec validation over gRPC, health and reflection, a dead learner,
//! and the CLI against a real `praxis serve`.

mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use praxis_proto::grpc::{
    DsrOverrides, EnvOverrides, EnvRandomize, GetRunRequest, HippoOverrides, ListRunsRequest, PpoOverrides, ResumeRunRequest, RunSpec,
    RunState, StartRunRequest, StopRunRequest, WatchRunRequest,
};
use tonic::Code;

fn ppo(overrides: PpoOverrides) -> RunSpec {
    RunSpec { ppo: Some(overrides), ..good_spec() }
}

fn dsr(overrides: DsrOverrides) -> RunSpec {
    RunSpec { algo: "dsr".into(), dsr: Some(overrides), ..good_spec() }
}

fn hippo(overrides: HippoOverrides) -> RunSpec {
    RunSpec { algo: "hippo".into(), hippo: Some(overrides), ..good_spec() }
}

/// slippery_push with `[env]` overrides.
fn env(overrides: EnvOverrides) -> RunSpec {
    RunSpec { task: "slippery_push".into(), env: Some(overrides), ..good_spec() }
}

fn gather(overrides: EnvOverrides) -> RunSpec {
    RunSpec { task: "snake_gather".into(), algo: "hippo".into(), env: Some(overrides), ..good_spec() }
}

fn range(table_friction: Vec<f64>) -> EnvRandomize {
    EnvRandomize { table_friction, ..Default::default() }
}

fn good_spec() -> RunSpec {
    RunSpec { actors: 2, epochs: 1, ..Default::default() }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_spec_field_is_named_in_invalid_argument_and_the_server_keeps_serving() {
    let server = TestServer::start("validate").await;
    let mut client = server.client().await;
    let cases: Vec<(&str, RunSpec)> = vec![
        ("task", RunSpec { task: "fly".into(), ..good_spec() }),
        ("algo", RunSpec { algo: "td3".into(), ..good_spec() }),
        ("actors", RunSpec { actors: 257, ..good_spec() }),
        ("max_actors", RunSpec { max_actors: 300, ..good_spec() }),
        ("max_actors", RunSpec { actors: 4, max_actors: 2, ..good_spec() }),
        ("envs_per_actor", RunSpec { envs_per_actor: 5000, ..good_spec() }),
        ("epochs", RunSpec { epochs: 2_000_000, ..good_spec() }),
        ("steps_per_epoch", RunSpec { steps_per_epoch: 3, ..good_spec() }),
        ("steps_per_epoch", RunSpec { steps_per_epoch: 200_000_000, ..good_spec() }),
        ("segment_steps", RunSpec { segment_steps: 2000, ..good_spec() }),
        ("run_id", RunSpec { run_id: "Bad/Id".into(), ..good_spec() }),
        ("run_id", RunSpec { run_id: "a".repeat(41), ..good_spec() }),
        ("ppo.learning_rate", ppo(PpoOverrides { learning_rate: Some(f64::NAN), ..Default::default() })),
        ("ppo.learning_rate", ppo(PpoOverrides { learning_rate: Some(0.0), ..Default::default() })),
        ("ppo.clip", ppo(PpoOverrides { clip: Some(1.5), ..Default::default() })),
        ("ppo.gamma", ppo(PpoOverrides { gamma: Some(-0.1), ..Default::default() })),
        ("ppo.gae_lambda", ppo(PpoOverrides { gae_lambda: Some(2.0), ..Default::default() })),
        ("ppo.entropy_coef", ppo(PpoOverrides { entropy_coef: Some(f64::INFINITY), ..Default::default() })),
        ("ppo.value_coef", ppo(PpoOverrides { value_coef: Some(-1.0), ..Default::default() })),
        ("ppo.update_epochs", ppo(PpoOverrides { update_epochs: Some(0), ..Default::default() })),
        ("ppo.minibatches", ppo(PpoOverrides { minibatches: Some(0), ..Default::default() })),
        ("ppo.max_grad_norm", ppo(PpoOverrides { max_grad_norm: Some(0.0), ..Default::default() })),
        ("ppo.target_kl", ppo(PpoOverrides { target_kl: Some(-1.0), ..Default::default() })),
        ("variant", RunSpec { variant: "upstream".into(), ..good_spec() }),
        ("variant", RunSpec { task: "reach".into(), variant: "downstream".into(), ..good_spec() }),
        ("algo", RunSpec { algo: "dsr".into(), task: "reach".into(), ..good_spec() }),
        ("skills", RunSpec { algo: "dsr".into(), task: "slippery_push".into(), ..good_spec() }),
        (
            "skills",
            RunSpec { algo: "ppo_bc".into(), task: "table_cleanup".into(), skills: "/nonexistent/skills.bin".into(), ..good_spec() },
        ),
        // A run folder is one inside the runs root, named relative to it.
        ("run_dir", RunSpec { run_dir: "/tmp/praxis-outside".into(), ..good_spec() }),
        ("run_dir", RunSpec { run_dir: "runs/../../outside".into(), ..good_spec() }),
        // A skills file for an algorithm that takes none is refused, not silently dropped.
        ("skills", RunSpec { algo: "ppo".into(), skills: "/etc/passwd".into(), ..good_spec() }),
        ("skills", RunSpec { skills: "skills.bin".into(), ..hippo(HippoOverrides::default()) }),
        ("actors × envs_per_actor", RunSpec { actors: 256, envs_per_actor: 1024, ..good_spec() }),
        ("steps_per_epoch × obs_dim", RunSpec { steps_per_epoch: 100_000_000, ..good_spec() }),
        ("keep_checkpoints", RunSpec { keep_checkpoints: 5000, ..good_spec() }),
        ("dsr.skill_objective", dsr(DsrOverrides { skill_objective: Some("episode".into()), ..Default::default() })),
        ("dsr.alpha_max", dsr(DsrOverrides { alpha_max: Some(1.5), ..Default::default() })),
        ("dsr.rnd_k", dsr(DsrOverrides { rnd_k: Some(f64::NAN), ..Default::default() })),
        ("dsr.rnd_c", dsr(DsrOverrides { rnd_c: Some(f64::INFINITY), ..Default::default() })),
        ("dsr.rnd_rounds", dsr(DsrOverrides { rnd_rounds: Some(5000), ..Default::default() })),
        ("dsr.rnd_learning_rate", dsr(DsrOverrides { rnd_learning_rate: Some(0.0), ..Default::default() })),
        ("dsr.reskill_k", dsr(DsrOverrides { reskill_k: Some(-1.0), ..Default::default() })),
        ("dsr.reskill_c", dsr(DsrOverrides { reskill_c: Some(f64::NAN), ..Default::default() })),
        ("dsr.spirl_target_kl", dsr(DsrOverrides { spirl_target_kl: Some(0.0), ..Default::default() })),
        ("dsr.spirl_kl_coef", dsr(DsrOverrides { spirl_kl_coef: Some(-0.5), ..Default::default() })),
        ("dsr.high_minibatches", dsr(DsrOverrides { high_minibatches: Some(0), ..Default::default() })),
        ("dsr.high_target_kl", dsr(DsrOverrides { high_target_kl: Some(-0.1), ..Default::default() })),
        ("dsr.low_init_log_std", dsr(DsrOverrides { low_init_log_std: Some(5.0), ..Default::default() })),
        ("hippo.latents", hippo(HippoOverrides { latents: Some(65), ..Default::default() })),
        ("hippo.min_period", hippo(HippoOverrides { min_period: Some(16), ..Default::default() })),
        ("hippo.max_period", hippo(HippoOverrides { max_period: Some(0), ..Default::default() })),
        ("hippo.clip", hippo(HippoOverrides { clip: Some(0.0), ..Default::default() })),
        ("hippo.learning_rate", hippo(HippoOverrides { learning_rate: Some(f64::NAN), ..Default::default() })),
        ("hippo.skill_learning_rate", hippo(HippoOverrides { skill_learning_rate: Some(-1.0), ..Default::default() })),
        ("hippo.gamma", hippo(HippoOverrides { gamma: Some(1.5), ..Default::default() })),
        ("hippo.update_epochs", hippo(HippoOverrides { update_epochs: Some(0), ..Default::default() })),
        ("hippo.skill_init_log_std", hippo(HippoOverrides { skill_init_log_std: Some(3.0), ..Default::default() })),
        // A hippo segment is one commitment: segment_steps must be the longest period.
        ("segment_steps", RunSpec { segment_steps: 10, ..hippo(HippoOverrides::default()) }),
        ("segment_steps", RunSpec { segment_steps: 15, ..hippo(HippoOverrides { random_period: Some(false), ..Default::default() }) }),
        // Adapting extracted skills needs a skills file, and demonstrations for the task.
        ("algo", RunSpec { task: "reach".into(), ..hippo(HippoOverrides { latents: Some(0), ..Default::default() }) }),
        // A setting the algo does not read is refused, naming both.
        ("ppo.clip", RunSpec { ppo: Some(PpoOverrides { clip: Some(0.15), ..Default::default() }), ..hippo(HippoOverrides::default()) }),
        ("dsr.rnd_k", RunSpec { algo: "ppo".into(), ..dsr(DsrOverrides { rnd_k: Some(-100.0), ..Default::default() }) }),
        ("skills", RunSpec { task: "slippery_push".into(), ..hippo(HippoOverrides { latents: Some(0), ..Default::default() }) }),
        // [env]: every constant in its range, ranges [low, high], and none for reach.
        ("env.table_friction", env(EnvOverrides { table_friction: Some(-1.0), ..Default::default() })),
        ("env.object_density", env(EnvOverrides { object_density: Some(0.0), ..Default::default() })),
        ("env.step_s", env(EnvOverrides { step_s: Some(f64::INFINITY), ..Default::default() })),
        ("env.max_steps", env(EnvOverrides { max_steps: Some(0), ..Default::default() })),
        ("env.obs_noise", env(EnvOverrides { obs_noise: Some(2.0), ..Default::default() })),
        ("env.randomize.table_friction", env(EnvOverrides { randomize: Some(range(vec![0.5])), ..Default::default() })),
        (
            "env.randomize.max_speed",
            env(EnvOverrides { randomize: Some(EnvRandomize { max_speed: vec![2.0, 1.0], ..Default::default() }), ..Default::default() }),
        ),
        ("env", RunSpec { env: Some(EnvOverrides { table_friction: Some(0.5), ..Default::default() }), ..good_spec() }),
        // Gather's constants are Gather's, the manipulation tasks' theirs; Gather's counts fit its arena.
        ("env.apples", env(EnvOverrides { apples: Some(4), ..Default::default() })),
        ("env.table_friction", gather(EnvOverrides { table_friction: Some(0.5), ..Default::default() })),
        ("env.mass_scale", gather(EnvOverrides { mass_scale: Some(0.0), ..Default::default() })),
        ("env.joint_damping", gather(EnvOverrides { joint_damping: Some(-1.0), ..Default::default() })),
        ("env.activity_range", gather(EnvOverrides { activity_range: Some(1.0), ..Default::default() })),
        ("env.apples", gather(EnvOverrides { apples: Some(30), bombs: Some(10), ..Default::default() })),
        (
            "env.randomize.inertia_scale",
            gather(EnvOverrides {
                randomize: Some(EnvRandomize { inertia_scale: vec![2.0, 1.0], ..Default::default() }),
                ..Default::default()
            }),
        ),
        ("env.max_steps", gather(EnvOverrides { max_steps: Some(20_001), ..Default::default() })),
        ("env.action_repeat", gather(EnvOverrides { action_repeat: Some(101), ..Default::default() })),
        // The snake has 5 bodies and 4 actuated joints; the block tasks none.
        ("env.scaled_bodies", gather(EnvOverrides { scaled_bodies: Some(6), ..Default::default() })),
        ("env.damped_joints", gather(EnvOverrides { damped_joints: Some(0), ..Default::default() })),
        ("env.scaled_bodies", env(EnvOverrides { scaled_bodies: Some(1), ..Default::default() })),
        // The ant's floor friction: not the snake's, and in range for the ant.
        ("env.floor_friction", gather(EnvOverrides { floor_friction: Some(0.5), ..Default::default() })),
        (
            "env.randomize.floor_friction",
            RunSpec {
                task: "ant_gather".into(),
                env: Some(EnvOverrides {
                    randomize: Some(EnvRandomize { floor_friction: vec![0.5, 20.0], ..Default::default() }),
                    ..Default::default()
                }),
                ..gather(EnvOverrides::default())
            },
        ),
    ];
    for (field, spec) in cases {
        let error = client.start_run(StartRunRequest { spec: Some(spec) }).await.unwrap_err();
        assert_eq!(error.code(), Code::InvalidArgument, "{field}: {error:?}");
        assert!(error.message().contains(&format!("{field} = ")), "the message should name {field}: {}", error.message());
    }
    // Several problems at once are all reported.
    let error =
        client.start_run(StartRunRequest { spec: Some(RunSpec { task: "fly".into(), actors: 999, ..good_spec() }) }).await.unwrap_err();
    assert!(error.message().contains("task = ") && error.message().contains("actors = "), "{}", error.message());

    // Every RPC that names a run: empty and malformed ids are INVALID_ARGUMENT naming
    // run_id; a well-formed unknown id is NOT_FOUND.
    let long = "a".repeat(41);
    for (code, run_id) in [
        (Code::InvalidArgument, ""),
        (Code::InvalidArgument, "Bad/Id"),
        (Code::InvalidArgument, long.as_str()),
        (Code::NotFound, "no-such-run"),
    ] {
        let errors = [
            client.get_run(GetRunRequest { run_id: run_id.into() }).await.unwrap_err(),
            client.stop_run(StopRunRequest { run_id: run_id.into() }).await.unwrap_err(),
            client.watch_run(WatchRunRequest { run_id: run_id.into() }).await.unwrap_err(),
        ];
        for error in errors {
            assert_eq!(error.code(), code, "{run_id:?}: {error:?}");
            assert!(error.message().contains("run_id = "), "{}", error.message());
        }
    }
    // No bad spec started a run, and the server still serves.
    assert!(client.list_runs(ListRunsRequest {}).await.unwrap().into_inner().runs.is_empty(), "no bad spec started a run");

    // A spec-less StartRun is a valid request for the built-in defaults.
    let started = client.start_run(StartRunRequest { spec: None }).await.expect("a spec-less StartRun runs the defaults").into_inner();
    assert_eq!(started.state, RunState::Running as i32, "{started:?}");
    let resolved = started.spec.clone().expect("the status carries the resolved spec");
    assert_eq!((resolved.task.as_str(), resolved.algo.as_str()), ("reach", "ppo"), "{resolved:?}");
    assert_eq!(started.epochs_total, 20, "{started:?}");
    assert!(started.run_id.starts_with("reach-"), "a generated id: {}", started.run_id);
    let stopped = client.stop_run(StopRunRequest { run_id: started.run_id.clone() }).await.unwrap().into_inner();
    assert_eq!(stopped.state, RunState::Stopped as i32);
    assert_nothing_left(&stopped);
    server.shutdown().await;
}

/// A host's first message, as `praxis host` sends it, with `build`.
fn host_hello(build: &str) -> praxis_proto::grpc::HostMessage {
    use praxis_proto::grpc::{HostHello, HostMessage, host_message};
    HostMessage {
        message: Some(host_message::Message::Hello(HostHello {
            name: "host-a".into(),
            actors: 1,
            build: build.into(),
            wire_version: u32::from(praxis_proto::WIRE_VERSION),
            run_id: String::new(),
        })),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_host_of_another_build_is_refused_naming_both_builds() {
    let server = TestServer::start("host-build").await;
    let channel = tonic::transport::Channel::from_shared(format!("http://{}", server.addr)).unwrap().connect().await.unwrap();
    let mut hosts = praxis_proto::grpc::hosts_client::HostsClient::new(channel);
    let refused = match hosts.join(tokio_stream::iter([host_hello("0.0.0-elsewhere")])).await {
        Ok(response) => response.into_inner().message().await.unwrap_err(),
        Err(status) => status,
    };
    assert_eq!(refused.code(), Code::FailedPrecondition);
    assert!(
        refused.message().contains("\"0.0.0-elsewhere\"") && refused.message().contains(praxis_coordinator::hosts::BUILD),
        "{}",
        refused.message()
    );
    // A stream that does not start with a hello is refused too.
    let heartbeat = praxis_proto::grpc::HostMessage {
        message: Some(praxis_proto::grpc::host_message::Message::Heartbeat(praxis_proto::grpc::HostHeartbeat {})),
    };
    let refused = match hosts.join(tokio_stream::iter([heartbeat])).await {
        Ok(response) => response.into_inner().message().await.unwrap_err(),
        Err(status) => status,
    };
    assert_eq!(refused.code(), Code::InvalidArgument, "{}", refused.message());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_are_served() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let server = TestServer::start("health").await;
    let url = format!("http://{}", server.addr);
    let channel = tonic::transport::Channel::from_shared(url).unwrap().connect().await.unwrap();
    let mut health = HealthClient::new(channel.clone());
    let response = health.check(HealthCheckRequest { service: "praxis.v1.Control".into() }).await.unwrap().into_inner();
    assert_eq!(response.status, ServingStatus::Serving as i32);

    let mut reflection = ServerReflectionClient::new(channel);
    let request = ServerReflectionRequest { host: String::new(), message_request: Some(MessageRequest::ListServices(String::new())) };
    let mut responses = reflection.server_reflection_info(tokio_stream::iter([request])).await.unwrap().into_inner();
    let Some(MessageResponse::ListServicesResponse(list)) = responses.message().await.unwrap().unwrap().message_response else {
        panic!("reflection should list services");
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(names.contains(&"praxis.v1.Control".to_string()), "{names:?}");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sigkilled_learner_fails_the_run_and_no_actor_outlives_it() {
    let server = TestServer::start("learner-death").await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec("learner-death", 2, 1000, 4096)).await;
    let learner = status.processes.iter().find(|p| p.role == "learner").unwrap().pid;
    let mut killed = false;
    let (_, status) = watch_to_end(&mut client, &status.run_id.clone(), |_| {
        if !killed {
            // SAFETY: kill(2) on a child process of this test's coordinator.
            unsafe { libc::kill(learner as libc::pid_t, libc::SIGKILL) };
            killed = true;
        }
    })
    .await;
    assert_eq!(status.state, RunState::Failed as i32, "{status:?}");
    assert_eq!(status.error, "learner killed by signal 9");
    for actor in status.processes.iter().filter(|p| p.role == "actor") {
        // Exit code 1 is the actor's own "learner is gone"; exit code 0 is the coordinator's
        // SIGTERM after its grace, for an actor whose send was held by back-pressure on the
        // dead learner's full buffer. Either way no actor outlives the learner.
        assert!(matches!(actor.exit.as_str(), "exit code 1" | "exit code 0"), "actor {}: {status:?}", actor.actor_id);
    }
    assert_nothing_left(&status);
    server.shutdown().await;
}

#[test]
fn the_cli_trains_inspects_and_stops_runs_on_a_real_server() {
    let runs = std::env::temp_dir().join(format!("praxis-cli-{}", std::process::id()));
    let (mut server, address) = serve_locally(&runs);
    let run_id = format!("cli-{}", std::process::id());
    let train = Command::new(PRAXIS)
        .args([
            "train",
            "--server",
            &address,
            "--task",
            "reach",
            "--actors",
            "2",
            "--epochs",
            "2",
            "--steps-per-epoch",
            "2048",
            "--run-id",
            &run_id,
        ])
        .output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&train.stdout);
    assert!(train.status.success(), "train failed: {stdout} {}", String::from_utf8_lossy(&train.stderr));
    assert!(stdout.contains(&format!("run {run_id} completed")), "{stdout}");
    assert!(stdout.contains("epoch    2"), "one line per epoch: {stdout}");

    let status = Command::new(PRAXIS).args(["status", "--server", &address, &run_id]).output_within(COMMAND_TIMEOUT);
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(status.contains("completed") && status.contains("epoch 2/2"), "{status}");
    let list = Command::new(PRAXIS).args(["status", "--server", &address]).output_within(COMMAND_TIMEOUT);
    assert!(String::from_utf8_lossy(&list.stdout).contains(&run_id));
    let watch = Command::new(PRAXIS).args(["watch", "--server", &address, &run_id]).output_within(COMMAND_TIMEOUT);
    let watch = String::from_utf8_lossy(&watch.stdout);
    assert!(watch.contains("epoch    1") && watch.contains("state: completed"), "{watch}");

    let long_id = format!("cli-long-{}", std::process::id());
    let mut long_run = Command::new(PRAXIS)
        .args(["train", "--server", &address, "--task", "reach", "--actors", "1", "--epochs", "100000", "--run-id", &long_id])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The run exists and is running before it is stopped (StopRun of an id not yet
    // registered would be NOT_FOUND, not a stop).
    wait_until("the long run to be listed as running", Duration::from_secs(60), || {
        let listed = Command::new(PRAXIS).args(["status", "--server", &address, &long_id]).output_within(COMMAND_TIMEOUT);
        listed.status.success() && String::from_utf8_lossy(&listed.stdout).contains("running")
    });
    let stop = Command::new(PRAXIS).args(["stop", "--server", &address, &long_id]).output_within(COMMAND_TIMEOUT);
    assert!(String::from_utf8_lossy(&stop.stdout).contains("stopped"), "{}", String::from_utf8_lossy(&stop.stdout));
    assert!(wait_child(&mut long_run, "praxis train", Duration::from_secs(60)).success(), "train exits cleanly when its run is stopped");
    let unknown = Command::new(PRAXIS).args(["status", "--server", &address, "nope"]).output_within(COMMAND_TIMEOUT);
    assert!(!unknown.status.success());
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("no such run"));

    // SAFETY: SIGINT to the server child: it stops its runs and exits.
    unsafe { libc::kill(server.id() as libc::pid_t, libc::SIGINT) };
    assert!(wait_child(&mut server, "praxis serve", Duration::from_secs(60)).success());
    let _ = std::fs::remove_dir_all(runs);
}

#[test]
fn train_reads_a_toml_spec_with_overrides_and_writes_the_resolved_one() {
    let root = std::env::temp_dir().join(format!("praxis-config-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let spec = root.join("run.toml");
    std::fs::write(&spec, "task = \"reach\"\nactors = 1\nepochs = 5\nsteps_per_epoch = 512\n[ppo]\nclip = 0.3\n").unwrap();
    let run_dir = root.join("run");
    let output = Command::new(PRAXIS)
        .args(["train", "--config"])
        .arg(&spec)
        .args(["--set", "ppo.clip=0.1", "--set", "epochs=1", "--run-dir"])
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let resolved = praxis_proto::config::RunConfig::load(&run_dir).unwrap();
    assert_eq!((resolved.ppo.clip, resolved.epochs, resolved.actors, resolved.steps_per_epoch), (0.1, 1, 1, 512));

    // Unknown fields are reported together; bad values are named by the coordinator.
    std::fs::write(&spec, "sede = 3\nactors = 1\n[ppo]\nclpi = 0.1\n").unwrap();
    let output = Command::new(PRAXIS).args(["train", "--config"]).arg(&spec).output_within(COMMAND_TIMEOUT);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("`sede`") && stderr.contains("`ppo.clpi`"), "{stderr}");
    std::fs::write(&spec, "task = \"reach\"\nactors = 1\n").unwrap();
    let output = Command::new(PRAXIS).args(["train", "--config"]).arg(&spec).args(["--set", "ppo.clip=5"]).output_within(COMMAND_TIMEOUT);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("ppo.clip = 5"), "{stderr}");
    let _ = std::fs::remove_dir_all(root);
}

/// `[env]` of a spec reaches config.toml, the actors and `praxis evaluate`: episodes cut at
/// `env.max_steps` = 20 (slippery_push's own limit is 100), with the table's friction drawn
/// per episode; a bad value is named.
#[test]
fn env_overrides_reach_the_actors_and_evaluation() {
    let root = std::env::temp_dir().join(format!("praxis-env-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let spec = root.join("run.toml");
    std::fs::write(
        &spec,
        "task = \"slippery_push\"\nalgo = \"ppo\"\nactors = 1\nepochs = 2\nsteps_per_epoch = 1024\n[env]\nmax_steps = 20\n",
    )
    .unwrap();
    let run_dir = root.join("run");
    let output = Command::new(PRAXIS)
        .args(["train", "--config"])
        .arg(&spec)
        .args(["--set", "env.randomize.table_friction=[0.2, 0.6]", "--run-dir"])
        .arg(&run_dir)
        .output_within(COMMAND_TIMEOUT);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let resolved = praxis_proto::config::RunConfig::load(&run_dir).unwrap();
    assert_eq!((resolved.env.max_steps, resolved.env.randomize.table_friction), (Some(20), Some([0.2, 0.6])));
    assert!(std::fs::read_to_string(run_dir.join("config.toml")).unwrap().contains("[env]"));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "episode_length").unwrap();
    for line in metrics.lines().skip(1) {
        let length: f64 = line.split(',').nth(column).unwrap().parse().unwrap();
        assert!(length > 0.0 && length <= 20.0, "episodes end by step 20: {line}");
    }
    let output = Command::new(PRAXIS).args(["evaluate"]).arg(&run_dir).args(["--episodes", "4"]).output_within(COMMAND_TIMEOUT);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(json["mean_length"].as_f64().unwrap() <= 20.0, "{stdout}");

    let output =
        Command::new(PRAXIS).args(["train", "--config"]).arg(&spec).args(["--set", "env.table_friction=-1"]).output_within(COMMAND_TIMEOUT);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("env.table_friction = -1"), "{stderr}");
    let _ = std::fs::remove_dir_all(root);
}

/// The status code of every RPC of the server (control, health, reflection) called through
/// `channel` with the `authorization` header `header`, by RPC name. The control RPCs name
/// an unknown run, so a server that lets them through answers NOT_FOUND (or
/// INVALID_ARGUMENT for the missing run folder), except StartRun, which starts a run that
/// is stopped again at once.
async fn codes_of_every_rpc(channel: &tonic::transport::Channel, header: Option<&str>) -> Vec<(&'static str, Code)> {
    use praxis_proto::grpc::{CheckpointRequest, EvaluateRequest, ResumeRunRequest, ScaleActorsRequest};
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::{ServerReflectionRequest, ServerReflectionResponse};

    let value = header.map(|v| v.parse::<tonic::metadata::MetadataValue<_>>().unwrap());
    let with = move |mut request: tonic::Request<()>| {
        if let Some(v) = &value {
            request.metadata_mut().insert("authorization", v.clone());
        }
        Ok(request)
    };
    fn code<T>(result: Result<T, tonic::Status>) -> Code {
        result.map_or_else(|s| s.code(), |_| Code::Ok)
    }
    let mut control = praxis_proto::grpc::control_client::ControlClient::with_interceptor(channel.clone(), with.clone());
    let unknown = || "no-such-run".to_string();
    let started = control.start_run(StartRunRequest { spec: Some(good_spec()) }).await;
    if let Ok(status) = &started {
        control.stop_run(StopRunRequest { run_id: status.get_ref().run_id.clone() }).await.unwrap();
    }
    let mut health = HealthClient::with_interceptor(channel.clone(), with.clone());
    let mut hosts = praxis_proto::grpc::hosts_client::HostsClient::with_interceptor(channel.clone(), with.clone());
    let mut reflection = ServerReflectionClient::with_interceptor(channel.clone(), with.clone());
    let mut reflection_v1alpha =
        tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient::with_interceptor(channel.clone(), with);
    let request_v1alpha = tonic_reflection::pb::v1alpha::ServerReflectionRequest {
        host: String::new(),
        message_request: Some(tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest::ListServices(String::new())),
    };
    let reflected_v1alpha = match reflection_v1alpha.server_reflection_info(tokio_stream::iter([request_v1alpha])).await {
        Ok(response) => response.into_inner().message().await.map(|_| ()),
        Err(status) => Err(status),
    };
    let request = ServerReflectionRequest { host: String::new(), message_request: Some(MessageRequest::ListServices(String::new())) };
    // A streaming RPC may be refused at the call or on its first message.
    let reflected: Result<Option<ServerReflectionResponse>, tonic::Status> =
        match reflection.server_reflection_info(tokio_stream::iter([request])).await {
            Ok(response) => response.into_inner().message().await,
            Err(status) => Err(status),
        };
    let joined = match hosts.join(tokio_stream::iter([host_hello(praxis_coordinator::hosts::BUILD)])).await {
        Ok(response) => response.into_inner().message().await.map(|_| ()),
        Err(status) => Err(status),
    };
    let watched = match control.watch_run(WatchRunRequest { run_id: unknown() }).await {
        Ok(response) => response.into_inner().message().await.map(|_| ()),
        Err(status) => Err(status),
    };
    vec![
        ("StartRun", code(started)),
        ("ListRuns", code(control.list_runs(ListRunsRequest {}).await)),
        ("GetRun", code(control.get_run(GetRunRequest { run_id: unknown() }).await)),
        ("WatchRun", code(watched)),
        ("StopRun", code(control.stop_run(StopRunRequest { run_id: unknown() }).await)),
        ("ResumeRun", code(control.resume_run(ResumeRunRequest { run_dir: "/nonexistent".into(), actors: 0 }).await)),
        ("ScaleActors", code(control.scale_actors(ScaleActorsRequest { run_id: unknown(), actors: 1, ..Default::default() }).await)),
        ("Evaluate", code(control.evaluate(EvaluateRequest { run_id: unknown(), ..Default::default() }).await)),
        ("Checkpoint", code(control.checkpoint(CheckpointRequest { run_id: unknown(), name: "best".into() }).await)),
        ("ListHosts", code(control.list_hosts(praxis_proto::grpc::ListHostsRequest {}).await)),
        ("Hosts/Join", code(joined)),
        ("Health", code(health.check(HealthCheckRequest { service: String::new() }).await)),
        ("Reflection", code(reflected)),
        ("Reflection v1alpha", code(reflected_v1alpha)),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_non_loopback_bind_needs_a_bearer_token_checked_on_every_rpc_but_health() {
    let runs = std::env::temp_dir().join(format!("praxis-auth-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    std::fs::create_dir_all(&runs).unwrap();
    // Without a token a non-loopback bind is refused outright.
    let refused = Command::new(PRAXIS).args(["serve", "--bind", "0.0.0.0:0"]).env_remove("PRAXIS_TOKEN").output_within(COMMAND_TIMEOUT);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("needs a bearer token"), "{}", String::from_utf8_lossy(&refused.stderr));
    let short = Command::new(PRAXIS).args(["serve", "--bind", "0.0.0.0:0"]).env("PRAXIS_TOKEN", "short").output_within(COMMAND_TIMEOUT);
    assert!(!short.status.success(), "a short token is refused");
    // deploy/k8s's placeholder secret is known to everyone: refused too.
    let placeholder = Command::new(PRAXIS)
        .args(["serve", "--bind", "0.0.0.0:0"])
        .env("PRAXIS_TOKEN", "change-me-before-deploying-praxis")
        .output_within(COMMAND_TIMEOUT);
    assert!(!placeholder.status.success());
    assert!(String::from_utf8_lossy(&placeholder.stderr).contains("placeholder"), "{}", String::from_utf8_lossy(&placeholder.stderr));

    // The token comes from --token-file here (PRAXIS_TOKEN is the other way, used by the CLI below).
    let token = "praxis-test-token-0123456789";
    let token_file = runs.join("token");
    std::fs::write(&token_file, format!("{token}\n")).unwrap();
    let mut server = Command::new(PRAXIS)
        .args(["serve", "--bind", "0.0.0.0:0", "--runs-root"])
        .arg(&runs)
        .arg("--token-file")
        .arg(&token_file)
        .env_remove("PRAXIS_TOKEN")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let bound = served_address(&mut server);
    let port = bound.rsplit(':').next().unwrap().to_string();
    let url = format!("http://127.0.0.1:{port}");
    let channel = tonic::transport::Endpoint::from_shared(url).unwrap().connect().await.unwrap();

    for header in [None, Some("Bearer wrong-token-0123456789"), Some(token)] {
        for (rpc, code) in codes_of_every_rpc(&channel, header).await {
            // Health tells only SERVING, to probes that cannot send headers (Kubernetes').
            let expected = if rpc == "Health" { Code::Ok } else { Code::Unauthenticated };
            assert_eq!(code, expected, "{rpc} with {header:?}");
        }
    }
    let expected = [
        ("StartRun", Code::Ok),
        ("ListRuns", Code::Ok),
        ("GetRun", Code::NotFound),
        ("WatchRun", Code::NotFound),
        ("StopRun", Code::NotFound),
        ("ResumeRun", Code::InvalidArgument),
        ("ScaleActors", Code::NotFound),
        ("Evaluate", Code::NotFound),
        ("Checkpoint", Code::NotFound),
        ("ListHosts", Code::Ok),
        // No run is running: a host waits for one.
        ("Hosts/Join", Code::Unavailable),
        ("Health", Code::Ok),
        ("Reflection", Code::Ok),
        ("Reflection v1alpha", Code::Ok),
    ];
    assert_eq!(codes_of_every_rpc(&channel, Some("Bearer praxis-test-token-0123456789")).await, expected);
    // The CLI sends PRAXIS_TOKEN.
    let address = format!("127.0.0.1:{port}");
    let status = Command::new(PRAXIS).args(["status", "--server", &address]).env("PRAXIS_TOKEN", token).output_within(COMMAND_TIMEOUT);
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let status = Command::new(PRAXIS).args(["status", "--server", &address]).env_remove("PRAXIS_TOKEN").output_within(COMMAND_TIMEOUT);
    assert!(!status.status.success() && String::from_utf8_lossy(&status.stderr).contains("authorization"));
    // SAFETY: SIGINT to the server child: it stops its runs and exits.
    unsafe { libc::kill(server.id() as libc::pid_t, libc::SIGINT) };
    assert!(wait_child(&mut server, "praxis serve", Duration::from_secs(60)).success());
    let _ = std::fs::remove_dir_all(runs);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_coordinator_rediscovers_runs_and_cleans_what_dead_processes_left() {
    use praxis_proto::grpc::ResumeRunRequest;
    let runs = std::env::temp_dir().join(format!("praxis-rediscover-{}", std::process::id()));
    let (mut first, address) = serve_locally(&runs);
    let mut client = praxis_proto::grpc::control_client::ControlClient::connect(format!("http://{address}")).await.unwrap();
    let spec = RunSpec {
        task: "reach".into(),
        actors: 1,
        epochs: 500,
        steps_per_epoch: 2048,
        run_id: format!("redisc-{}", std::process::id()),
        ..Default::default()
    };
    let status = client.start_run(StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
    let mut stream = client.watch_run(WatchRunRequest { run_id: status.run_id.clone() }).await.unwrap().into_inner();
    watch_until(&mut stream, "epoch 2", Duration::from_secs(300), |e| e.epoch >= 2).await;
    // The coordinator and every process of the run die at once, as in a power cut of the
    // control plane: nothing gets to clean up.
    for pid in status.processes.iter().map(|p| p.pid).chain([first.id()]) {
        // SAFETY: kill(2) on processes this test started (directly or through the server).
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    }
    wait_child(&mut first, "the SIGKILLed praxis serve", Duration::from_secs(30));
    for process in &status.processes {
        wait_until(&format!("{} {} (pid {}) to die", process.role, process.actor_id, process.pid), Duration::from_secs(30), || {
            !process_exists(process.pid)
                || std::fs::read_to_string(format!("/proc/{}/stat", process.pid)).map_or(true, |s| s.contains(") Z "))
        });
    }
    assert!(!files_mentioning(&status.run_id).is_empty(), "the killed processes leave shared memory behind");

    let (mut second, address) = serve_locally(&runs);
    let mut client = praxis_proto::grpc::control_client::ControlClient::connect(format!("http://{address}")).await.unwrap();
    let listed = client.list_runs(ListRunsRequest {}).await.unwrap().into_inner().runs;
    let found = listed.iter().find(|r| r.run_id == status.run_id).expect("the run is rediscovered");
    assert_eq!(found.state, RunState::Failed as i32, "{found:?}");
    assert!(found.error.contains("interrupted") && found.epoch >= 2, "{found:?}");
    assert!(files_mentioning(&status.run_id).is_empty(), "left: {:?}", files_mentioning(&status.run_id));
    // And it is resumable: the resumed run trains on from the epoch after its checkpoint.
    let checkpoint = praxis_learner::checkpoint::read_state(
        &praxis_learner::checkpoint::latest(std::path::Path::new(&found.run_dir)).expect("the run left a checkpoint"),
    )
    .unwrap();
    let resumed = client.resume_run(ResumeRunRequest { run_dir: found.run_dir.clone(), actors: 0 }).await.unwrap().into_inner();
    assert_eq!(resumed.state, RunState::Running as i32);
    let mut stream = client.watch_run(WatchRunRequest { run_id: resumed.run_id.clone() }).await.unwrap().into_inner();
    let next = watch_until(&mut stream, "an epoch of the resumed run", Duration::from_secs(300), |_| true).await.remove(0);
    assert_eq!(next.epoch, checkpoint.epoch + 1, "the resumed run continues at the epoch after its checkpoint");
    assert_eq!(next.policy_version, u64::from(next.epoch));
    assert_eq!(next.total_env_steps, checkpoint.total_env_steps + next.env_steps, "steps go on from the checkpoint's");
    let stopped = client.stop_run(StopRunRequest { run_id: resumed.run_id.clone() }).await.unwrap().into_inner();
    assert_eq!(stopped.state, RunState::Stopped as i32);
    // SAFETY: SIGINT to the server child: it stops its runs and exits.
    unsafe { libc::kill(second.id() as libc::pid_t, libc::SIGINT) };
    assert!(wait_child(&mut second, "praxis serve", Duration::from_secs(60)).success());
    let _ = std::fs::remove_dir_all(runs);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_and_checkpoint_snapshots_of_a_trained_run() {
    use praxis_proto::grpc::{CheckpointRequest, EvaluateRequest};
    let server = TestServer::start("evaluate").await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec("evaluate", 2, 6, 4096)).await;
    let (_, status) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
    assert_eq!(status.state, RunState::Completed as i32);
    let run_id = status.run_id.clone();

    let evaluation =
        client.evaluate(EvaluateRequest { run_id: run_id.clone(), episodes: 20, ..Default::default() }).await.unwrap().into_inner();
    assert_eq!((evaluation.episodes, evaluation.epoch), (20, 6), "{evaluation:?}");
    assert!(evaluation.success_rate >= 0.5, "the trained reach policy, acting with its mean: {evaluation:?}");
    assert!((evaluation.mean_return - evaluation.success_rate).abs() < 1e-9, "sparse reward: return = success");

    let snapshot = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: "best".into() }).await.unwrap().into_inner();
    assert_eq!(snapshot.epoch, 6);
    assert!(std::path::Path::new(&snapshot.path).join("state.json").is_file());
    let again = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: "best".into() }).await.unwrap_err();
    assert_eq!(again.code(), Code::AlreadyExists);
    // A stale temporary folder of an earlier copy is not reused: the copy is fresh, and it
    // verifies against the manifest.
    let checkpoints = std::path::Path::new(&status.run_dir).join("checkpoints");
    std::fs::create_dir_all(checkpoints.join("second.tmp")).unwrap();
    std::fs::write(checkpoints.join("second.tmp/model.bpk"), b"stale").unwrap();
    let second = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: "second".into() }).await.unwrap().into_inner();
    praxis_proto::checkpoint::verify(std::path::Path::new(&second.path)).expect("the snapshot verifies");
    // Eight calls of one name at once: one copies, the others find it there.
    let same: Vec<_> = (0..8)
        .map(|_| {
            let mut client = client.clone();
            let run_id = run_id.clone();
            tokio::spawn(async move { client.checkpoint(CheckpointRequest { run_id, name: "raced".into() }).await.map(|_| ()) })
        })
        .collect();
    let mut codes = Vec::new();
    for call in same {
        codes.push(call.await.unwrap().map_or_else(|e| e.code(), |()| Code::Ok));
    }
    assert_eq!(codes.iter().filter(|c| **c == Code::Ok).count(), 1, "{codes:?}");
    assert!(codes.iter().all(|c| matches!(c, Code::Ok | Code::AlreadyExists)), "{codes:?}");
    // Snapshots per run are bounded (max_snapshots_per_run, 64 by default).
    let mut refused = None;
    for n in 0..70 {
        if let Err(e) = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: format!("s{n}") }).await {
            refused = Some((n, e));
            break;
        }
    }
    let (n, refused) = refused.expect("snapshots are bounded");
    assert_eq!((n, refused.code()), (61, Code::ResourceExhausted), "{refused:?}");
    assert!(refused.message().contains("max_snapshots_per_run = 64"), "{}", refused.message());
    let from_snapshot = client
        .evaluate(EvaluateRequest {
            run_id: run_id.clone(),
            checkpoint: snapshot.path.clone(),
            episodes: 20,
            seed: 0,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(from_snapshot.success_rate, evaluation.success_rate, "deterministic: the same checkpoint, seed and episodes");

    for (field, request) in [
        ("episodes", EvaluateRequest { run_id: run_id.clone(), episodes: 20_000, ..Default::default() }),
        ("checkpoint", EvaluateRequest { run_id: run_id.clone(), checkpoint: "/nonexistent".into(), ..Default::default() }),
        ("run_id", EvaluateRequest { run_id: "Bad/Id".into(), ..Default::default() }),
    ] {
        let error = client.evaluate(request).await.unwrap_err();
        assert_eq!(error.code(), Code::InvalidArgument, "{field}");
        assert!(error.message().contains(&format!("{field} = ")), "{field}: {}", error.message());
    }
    let error = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: "Bad Name".into() }).await.unwrap_err();
    assert!(error.code() == Code::InvalidArgument && error.message().contains("name = "), "{error:?}");
    // The learner's own checkpoints are epoch-NNNNNN (written, pruned): a snapshot may not
    // take such a name.
    let error = client.checkpoint(CheckpointRequest { run_id: run_id.clone(), name: "epoch-000099".into() }).await.unwrap_err();
    assert!(error.code() == Code::InvalidArgument && error.message().contains("\"epoch-\""), "{error:?}");
    let error = client.evaluate(EvaluateRequest { run_id: "no-such-run".into(), ..Default::default() }).await.unwrap_err();
    assert_eq!(error.code(), Code::NotFound);

    // 100 Evaluate calls at once: past max_evaluations (4) they are refused naming the
    // limit, and the server answers other calls meanwhile.
    let calls: Vec<_> = (0..100)
        .map(|seed| {
            let mut client = client.clone();
            let request = EvaluateRequest { run_id: run_id.clone(), episodes: 20, seed, ..Default::default() };
            tokio::spawn(async move { client.evaluate(request).await })
        })
        .collect();
    let status_meanwhile =
        tokio::time::timeout(Duration::from_secs(5), client.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() })).await;
    assert!(status_meanwhile.expect("GetRun answered while the evaluations run").is_ok());
    let (mut answered, mut refused) = (0, 0);
    for call in calls {
        match call.await.unwrap() {
            Ok(_) => answered += 1,
            Err(error) => {
                assert_eq!(error.code(), Code::ResourceExhausted, "{error:?}");
                assert!(error.message().starts_with("max_evaluations = 4: "), "{}", error.message());
                refused += 1;
            }
        }
    }
    println!("100 concurrent Evaluate calls: {answered} answered, {refused} refused");
    assert!(answered >= 4 && refused > 0, "{answered} answered, {refused} refused");

    // Confinement: a checkpoint is one of the run's own, by name or inside its folder; a
    // run to resume is one inside the runs root, also through `..` or a symlink.
    let by_name = client
        .evaluate(EvaluateRequest { run_id: run_id.clone(), checkpoint: "best".into(), episodes: 20, ..Default::default() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(by_name.success_rate, evaluation.success_rate, "the snapshot by its name");
    let outside = std::env::temp_dir().join(format!("praxis-outside-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&outside);
    // A folder that looks like a checkpoint and a run, but lies outside.
    let copy = |from: &std::path::Path, to: &std::path::Path| {
        std::fs::create_dir_all(to).unwrap();
        for entry in std::fs::read_dir(from).unwrap().flatten().filter(|e| e.path().is_file()) {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    };
    copy(std::path::Path::new(&snapshot.path), &outside.join("checkpoint"));
    copy(std::path::Path::new(&status.run_dir), &outside.join("run"));
    let checkpoints = std::path::Path::new(&status.run_dir).join("checkpoints");
    std::os::unix::fs::symlink(outside.join("checkpoint"), checkpoints.join("linked")).unwrap();
    std::os::unix::fs::symlink(outside.join("run"), server.runs_root.join("linked-run")).unwrap();
    for value in [outside.join("checkpoint").display().to_string(), "../../../outside".into(), "linked".into()] {
        let error = client.evaluate(EvaluateRequest { run_id: run_id.clone(), checkpoint: value.clone(), ..Default::default() }).await;
        let error = error.unwrap_err();
        assert_eq!(error.code(), Code::InvalidArgument, "{value}: {error:?}");
        assert!(error.message().starts_with("checkpoint = "), "{value}: {}", error.message());
    }
    for value in [outside.join("run").display().to_string(), "linked-run".into(), format!("{}/../../etc", status.run_dir)] {
        let error = client.resume_run(ResumeRunRequest { run_dir: value.clone(), actors: 0 }).await.unwrap_err();
        assert_eq!(error.code(), Code::InvalidArgument, "{value}: {error:?}");
        assert!(error.message().starts_with("run_dir = "), "{value}: {}", error.message());
    }
    assert!(!outside.join("run/logs").exists(), "nothing was started in the folder outside");
    let _ = std::fs::remove_dir_all(&outside);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_or_sigint_of_praxis_serve_ends_every_run_process_and_leaves_no_shared_memory() {
    for (signal, name) in [(libc::SIGTERM, "term"), (libc::SIGINT, "int")] {
        let runs = std::env::temp_dir().join(format!("praxis-signal-{name}-{}", std::process::id()));
        let (mut server, address) = serve_locally(&runs);
        let mut client = praxis_proto::grpc::control_client::ControlClient::connect(format!("http://{address}")).await.unwrap();
        let spec = RunSpec { run_id: format!("sig{name}-{}", std::process::id()), ..reach_spec("unused", 2, 1000, 4096) };
        let status = client.start_run(StartRunRequest { spec: Some(spec) }).await.unwrap().into_inner();
        let mut stream = client.watch_run(WatchRunRequest { run_id: status.run_id.clone() }).await.unwrap().into_inner();
        watch_until(&mut stream, "a first epoch", Duration::from_secs(300), |_| true).await;
        assert!(!files_mentioning(&status.run_id).is_empty());
        // SAFETY: a signal to the server child this test started.
        unsafe { libc::kill(server.id() as libc::pid_t, signal) };
        let exit = wait_child(&mut server, "praxis serve", Duration::from_secs(60));
        assert!(exit.success(), "{name}: the server stops its runs and exits cleanly: {exit:?}");
        // It waited for its runs' processes (its children), so none of them exists now.
        for process in &status.processes {
            assert!(
                !process_exists(process.pid),
                "{name}: {} {} (pid {}) outlived the server",
                process.role,
                process.actor_id,
                process.pid
            );
        }
        assert!(files_mentioning(&status.run_id).is_empty(), "{name}: left {:?}", files_mentioning(&status.run_id));
        let _ = std::fs::remove_dir_all(runs);
    }
}

/// 32 StartRun calls at once against `max_runs` = 1: exactly one run starts and the rest
/// are refused naming the limit, since counting the runs and reserving the id are one step;
/// the one started runs to its end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_starts_never_pass_max_runs() {
    let limits = praxis_coordinator::Limits { max_runs: 1, ..Default::default() };
    let server = TestServer::start_with_limits("max-runs-race", limits).await;
    let client = server.client().await;
    let calls: Vec<_> = (0..32)
        .map(|i| {
            let mut client = client.clone();
            tokio::spawn(
                async move { client.start_run(StartRunRequest { spec: Some(reach_spec(&format!("race-{i}"), 1, 1, 2048)) }).await },
            )
        })
        .collect();
    let mut started = Vec::new();
    for call in calls {
        match call.await.unwrap() {
            Ok(status) => started.push(status.into_inner()),
            Err(error) => {
                assert_eq!(error.code(), Code::ResourceExhausted, "{error:?}");
                assert!(error.message().starts_with("max_runs = 1: 1 runs are running or starting"), "{}", error.message());
            }
        }
    }
    assert_eq!(started.len(), 1, "exactly one of 32 starts: {:?}", started.iter().map(|s| &s.run_id).collect::<Vec<_>>());
    let (_, status) = watch_to_end(&mut client.clone(), &started[0].run_id, |_| {}).await;
    assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
    assert_nothing_left(&status);
    server.shutdown().await;
}

/// Every stated bound of one coordinator is enforced, refused with RESOURCE_EXHAUSTED
/// naming the limit, and frees its place again: concurrent runs, WatchRun streams per run,
/// free space of the run store; an oversized request is refused by the decoder's limit.
/// The server keeps serving through all of it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_resource_limit_is_refused_with_resource_exhausted_naming_it() {
    let limits = praxis_coordinator::Limits { max_runs: 1, max_watchers_per_run: 2, ..Default::default() };
    let server = TestServer::start_with_limits("limits", limits).await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec("limits", 1, 1000, 2048)).await;

    let second = client.start_run(StartRunRequest { spec: Some(reach_spec("limits-2", 1, 1, 2048)) }).await.unwrap_err();
    assert_eq!(second.code(), Code::ResourceExhausted, "{second:?}");
    assert!(second.message().starts_with("max_runs = 1: 1 runs are running or starting"), "{}", second.message());

    let watch = |client: &mut praxis_proto::grpc::control_client::ControlClient<tonic::transport::Channel>| {
        let mut client = client.clone();
        let run_id = status.run_id.clone();
        async move { client.watch_run(WatchRunRequest { run_id }).await }
    };
    let first = watch(&mut client).await.unwrap().into_inner();
    let _kept = watch(&mut client).await.unwrap().into_inner();
    let third = watch(&mut client).await.unwrap_err();
    assert_eq!(third.code(), Code::ResourceExhausted);
    assert!(third.message().starts_with("max_watchers_per_run = 2: run "), "{}", third.message());
    // A closed stream frees its place (once the server notices the client has gone).
    drop(first);
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let _again = loop {
        match watch(&mut client).await {
            Ok(stream) => break stream.into_inner(),
            Err(e) if e.code() == Code::ResourceExhausted && std::time::Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(50)).await
            }
            Err(e) => panic!("a watcher's place was not freed: {e:?}"),
        }
    };

    // A request past the decoder's limit (1 MiB) is refused before it is decoded — tonic's
    // decoder answers OUT_OF_RANGE with the limit in its message — and the server goes on.
    let huge = RunSpec { run_id: "x".repeat(2 << 20), ..reach_spec("huge", 1, 1, 2048) };
    let refused = client.start_run(StartRunRequest { spec: Some(huge) }).await.unwrap_err();
    assert_eq!(refused.code(), Code::OutOfRange, "{refused:?}");
    assert!(refused.message().contains("the limit is: 1048576 bytes"), "{}", refused.message());
    client.list_runs(ListRunsRequest {}).await.expect("the server keeps serving");

    // Once the run is stopped another may start.
    client.stop_run(StopRunRequest { run_id: status.run_id.clone() }).await.unwrap();
    let next = client.start_run(StartRunRequest { spec: Some(reach_spec("limits-3", 1, 1, 2048)) }).await.expect("a place is free again");
    let (_, done) = watch_to_end(&mut client, &next.into_inner().run_id, |_| {}).await;
    assert_eq!(done.state, RunState::Completed as i32);
    server.shutdown().await;

    // A run store with less free space than the coordinator asks for.
    let limits = praxis_coordinator::Limits { min_free_bytes: u64::MAX, ..Default::default() };
    let server = TestServer::start_with_limits("nospace", limits).await;
    let mut client = server.client().await;
    let refused = client.start_run(StartRunRequest { spec: Some(reach_spec("nospace", 1, 1, 2048)) }).await.unwrap_err();
    assert_eq!(refused.code(), Code::ResourceExhausted);
    assert!(refused.message().starts_with(&format!("min_free_bytes = {}: the run store ", u64::MAX)), "{}", refused.message());
    assert!(client.list_runs(ListRunsRequest {}).await.unwrap().into_inner().runs.is_empty(), "nothing was started");
    server.shutdown().await;

    // A run store past its size cap: one run fits (its estimated writing among them), and
    // once the root holds more than the cap the next is refused until room is made.
    let cap = 32u64 << 20;
    let limits = praxis_coordinator::Limits { max_store_bytes: cap, ..Default::default() };
    let server = TestServer::start_with_limits("storecap", limits).await;
    let mut client = server.client().await;
    let first = client.start_run(StartRunRequest { spec: Some(reach_spec("storecap-1", 1, 1000, 2048)) }).await.unwrap().into_inner();
    let mut stream = client.watch_run(WatchRunRequest { run_id: first.run_id.clone() }).await.unwrap().into_inner();
    watch_until(&mut stream, "epoch 2", Duration::from_secs(300), |e| e.epoch >= 2).await;
    let done = client.stop_run(StopRunRequest { run_id: first.run_id.clone() }).await.unwrap().into_inner();
    assert_eq!(done.state, RunState::Stopped as i32, "stopped, so resumable");
    // Other data in the root takes it past the cap.
    let filler = server.runs_root.join("filler.bin");
    std::fs::write(&filler, vec![0u8; cap as usize]).unwrap();
    let refused = client.start_run(StartRunRequest { spec: Some(reach_spec("storecap-2", 1, 1, 2048)) }).await.unwrap_err();
    assert_eq!(refused.code(), Code::ResourceExhausted);
    assert!(refused.message().starts_with(&format!("max_store_bytes = {cap}: the runs root ")), "{}", refused.message());
    let resumed = client.resume_run(ResumeRunRequest { run_dir: done.run_dir.clone(), actors: 0 }).await.unwrap_err();
    assert_eq!(resumed.code(), Code::ResourceExhausted, "ResumeRun is admitted the same way: {resumed:?}");
    std::fs::remove_file(&filler).unwrap();
    let next = client.start_run(StartRunRequest { spec: Some(reach_spec("storecap-3", 1, 1, 2048)) }).await.expect("room again");
    let (_, done) = watch_to_end(&mut client, &next.into_inner().run_id, |_| {}).await;
    assert_eq!(done.state, RunState::Completed as i32);
    server.shutdown().await;
}

/// A run folder reached through a symlink out of the runs root is refused and nothing is
/// written where the link points; a relative folder inside the root is where the run lands.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_folder_through_a_symlink_out_of_the_root_is_refused_and_nothing_is_written_there() {
    let server = TestServer::start("symlinked-root").await;
    let mut client = server.client().await;
    let outside = std::env::temp_dir().join(format!("praxis-outside-root-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&outside);
    std::fs::create_dir_all(&outside).unwrap();
    std::os::unix::fs::symlink(&outside, server.runs_root.join("link")).unwrap();
    let spec = RunSpec { run_dir: "link/run".into(), ..good_spec() };
    let error = client.start_run(StartRunRequest { spec: Some(spec) }).await.unwrap_err();
    assert_eq!(error.code(), Code::InvalidArgument);
    assert!(
        error.message().contains("run_dir = \"link/run\"") && error.message().contains("leads out of the runs root"),
        "{}",
        error.message()
    );
    assert_eq!(std::fs::read_dir(&outside).unwrap().count(), 0, "nothing written outside the root");
    // Links planted inside a run folder are not followed either: a logs folder and a
    // config.toml pointing out.
    std::fs::create_dir_all(server.runs_root.join("planted")).unwrap();
    std::os::unix::fs::symlink(&outside, server.runs_root.join("planted/logs")).unwrap();
    std::fs::create_dir_all(server.runs_root.join("planted2")).unwrap();
    std::os::unix::fs::symlink(outside.join("config.toml"), server.runs_root.join("planted2/config.toml")).unwrap();
    for name in ["planted", "planted2"] {
        let spec = RunSpec { run_dir: name.into(), ..good_spec() };
        assert!(client.start_run(StartRunRequest { spec: Some(spec) }).await.is_err(), "{name}");
        assert_eq!(std::fs::read_dir(&outside).unwrap().count(), 0, "{name}: nothing written through the link");
    }
    let inside = RunSpec { run_dir: "nested/run".into(), ..reach_spec("inside-root", 1, 1, 2048) };
    let status = start(&mut client, inside).await;
    let (_, status) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
    assert_eq!(status.state, RunState::Completed as i32, "{status:?}");
    assert_eq!(std::path::Path::new(&status.run_dir), server.runs_root.join("nested/run"));
    let _ = std::fs::remove_dir_all(&outside);
    server.shutdown().await;
}

/// The resident memory of this process (the in-process coordinator's), in KiB.
fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok()).unwrap()
}

/// A skills path outside the server's skills root (absolute, through `..` or through a
/// symlink), a special file or one larger than a skills file may be is refused before it is
/// read — promptly, and without the server's memory growing — where reading `/dev/zero`
/// used to grow it until it was killed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_skills_file_outside_the_skills_root_special_or_oversized_is_refused_before_it_is_read() {
    let server = TestServer::start("skills-files").await;
    let mut client = server.client().await;
    let dir = skills_root().join(format!("refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big-skills.bin");
    std::fs::File::create(&big).unwrap().set_len(praxis_proto::skills::MAX_SKILLS_BYTES + 1).unwrap();
    let fifo = dir.join("fifo.bin");
    let c_fifo = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: mkfifo(3) with a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_fifo.as_ptr(), 0o600) }, 0, "mkfifo {}", fifo.display());
    // A file outside the root, reached by a link planted inside it and by `..`.
    let outside = server.runs_root.join("outside-skills.bin");
    std::fs::copy(block_skills(), &outside).unwrap();
    std::os::unix::fs::symlink(&outside, dir.join("link.bin")).unwrap();
    let beside = skills_root().parent().unwrap().join(format!("beside-{}.bin", std::process::id()));
    std::fs::copy(block_skills(), &beside).unwrap();
    let up = format!("../{}", beside.file_name().unwrap().to_str().unwrap());
    let before = rss_kib();
    for (path, needle) in [
        ("/dev/zero".to_string(), "inside the skills root"),
        (outside.display().to_string(), "inside the skills root"),
        (dir.join("link.bin").display().to_string(), "inside the skills root"),
        (up, "inside the skills root"),
        (fifo.display().to_string(), "not a regular file"),
        (big.display().to_string(), "a skills file is at most"),
    ] {
        let spec = RunSpec { algo: "ppo_bc".into(), task: "table_cleanup".into(), skills: path.clone(), ..good_spec() };
        let answer = tokio::time::timeout(Duration::from_secs(10), client.start_run(StartRunRequest { spec: Some(spec) })).await;
        let error = answer.expect("answered promptly").unwrap_err();
        assert_eq!(error.code(), Code::InvalidArgument, "{path}");
        assert!(error.message().contains(&format!("skills = {path:?}")) && error.message().contains(needle), "{path}: {}", error.message());
    }
    // The same file inside the root, named relative to it, is taken.
    let inside = dir.join("skills.bin");
    std::fs::copy(block_skills(), &inside).unwrap();
    let relative = inside.strip_prefix(skills_root()).unwrap().display().to_string();
    let spec = RunSpec { algo: "dsr".into(), task: "slippery_push".into(), skills: relative, actors: 1, epochs: 1, ..Default::default() };
    let status = client.start_run(StartRunRequest { spec: Some(spec) }).await.expect("a skills file inside the root is taken").into_inner();
    assert_eq!(status.spec.as_ref().map(|s| s.skills.as_str()), Some(inside.canonicalize().unwrap().to_str().unwrap()));
    client.stop_run(StopRunRequest { run_id: status.run_id.clone() }).await.unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_file(&beside).unwrap();
    let grown = rss_kib().saturating_sub(before);
    assert!(grown < 64 * 1024, "the server's memory grew by {grown} KiB");
    server.shutdown().await;
}

/// Finished runs past `max_finished_runs` leave the coordinator's memory (ListRuns) but
/// not its store: GetRun still answers for them from their folders.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn finished_runs_past_the_limit_leave_memory_and_are_still_found_on_disk() {
    let limits = praxis_coordinator::Limits { max_finished_runs: 1, ..Default::default() };
    let server = TestServer::start_with_limits("evict", limits).await;
    let mut client = server.client().await;
    let mut ids = Vec::new();
    for n in 0..3 {
        let status = start(&mut client, reach_spec(&format!("evict-{n}-{}", std::process::id()), 1, 1, 512)).await;
        let (_, ended) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
        assert_eq!(ended.state, RunState::Completed as i32);
        ids.push(status.run_id);
    }
    let listed: Vec<String> =
        client.list_runs(praxis_proto::grpc::ListRunsRequest {}).await.unwrap().into_inner().runs.into_iter().map(|r| r.run_id).collect();
    assert!(!listed.contains(&ids[0]) && listed.contains(&ids[1]) && listed.contains(&ids[2]), "{listed:?} of {ids:?}");
    let first =
        client.get_run(praxis_proto::grpc::GetRunRequest { run_id: ids[0].clone() }).await.expect("found in its folder").into_inner();
    assert_eq!((first.state, first.epoch), (RunState::Completed as i32, 1), "{first:?}");
    server.shutdown().await;
}

/// 8 Checkpoint calls at once on a run found in its folder (forgotten from memory past
/// `max_finished_runs`) against `max_snapshots_per_run` = 1: exactly one snapshot is made,
/// since every call shares the one handle of the run, and so its snapshot lock.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_checkpoints_of_a_run_found_on_disk_keep_to_max_snapshots_per_run() {
    let limits = praxis_coordinator::Limits { max_finished_runs: 1, max_snapshots_per_run: 1, ..Default::default() };
    let server = TestServer::start_with_limits("snapshot-race", limits).await;
    let mut client = server.client().await;
    let mut ids = Vec::new();
    // A finished run leaves memory when a later start finds more than 1 finished.
    for n in 0..3 {
        let status = start(&mut client, reach_spec(&format!("snapshot-race-{n}"), 1, 1, 512)).await;
        let (_, ended) = watch_to_end(&mut client, &status.run_id, |_| {}).await;
        assert_eq!(ended.state, RunState::Completed as i32);
        ids.push(status.run_id);
    }
    let listed: Vec<String> =
        client.list_runs(praxis_proto::grpc::ListRunsRequest {}).await.unwrap().into_inner().runs.into_iter().map(|r| r.run_id).collect();
    assert!(!listed.contains(&ids[0]), "the first run is only on disk: {listed:?}");
    let calls: Vec<_> = (0..8)
        .map(|i| {
            let mut client = client.clone();
            let request = praxis_proto::grpc::CheckpointRequest { run_id: ids[0].clone(), name: format!("snap-{i}") };
            tokio::spawn(async move { client.checkpoint(request).await })
        })
        .collect();
    let mut made = 0;
    for call in calls {
        match call.await.unwrap() {
            Ok(_) => made += 1,
            Err(error) => {
                assert_eq!(error.code(), Code::ResourceExhausted, "{error:?}");
                assert!(error.message().starts_with("max_snapshots_per_run = 1: "), "{}", error.message());
            }
        }
    }
    assert_eq!(made, 1, "one snapshot of 8 concurrent calls");
    server.shutdown().await;
}

/// The sweep of a run id's shared-memory files leaves them while any node of them is alive:
/// a second coordinator on the machine starting a run of the same id (its launch sweeps
/// the id's leftovers) does not take the live segments of the first one's run.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shared_memory_sweep_leaves_a_live_runs_files_in_place() {
    let server = TestServer::start("sweep-live").await;
    let mut client = server.client().await;
    let status = start(&mut client, reach_spec(&format!("sweep-live-{}", std::process::id()), 1, 100_000, 512)).await;
    let run_id = status.run_id.clone();
    let epoch = |status: &praxis_proto::grpc::RunStatus| status.epoch;
    let mut seen = 0;
    wait_until_async("the run's first epoch", Duration::from_secs(60), async || {
        seen = epoch(&client.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner());
        seen > 0
    })
    .await;
    let instance = praxis_proto::config::RunConfig::load(std::path::Path::new(&status.run_dir)).unwrap().instance;
    let files = praxis_coordinator::cleanup::leftover_files(&run_id, &instance);
    assert!(!files.is_empty(), "a running run has shared-memory files");
    assert_eq!(files, praxis_proto::services::all_run_files(&run_id), "one launch, one instance");
    // Another launch of the id (another instance) sweeps its own files only, and a sweep
    // of this launch's leaves them while its nodes live.
    let id = run_id.clone();
    let swept = tokio::task::spawn_blocking(move || {
        let other = praxis_coordinator::cleanup::remove_run_resources(&id, "0123abcd");
        other.into_iter().chain(praxis_coordinator::cleanup::remove_run_resources(&id, &instance)).collect::<Vec<_>>()
    })
    .await
    .unwrap();
    assert!(swept.is_empty(), "live files swept: {swept:?}");
    assert!(files.iter().all(|f| f.exists()), "every file of the live run is still there");
    let before = seen;
    wait_until_async("an epoch after the sweep", Duration::from_secs(60), async || {
        epoch(&client.get_run(praxis_proto::grpc::GetRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner()) > before
    })
    .await;
    client.stop_run(StopRunRequest { run_id }).await.unwrap();
    server.shutdown().await;
}

/// A run whose estimated footprint does not fit the server's budgets is refused before it
/// starts, naming the limit and the spec fields the estimate grows with: the learner's
/// memory (steps_per_epoch), the shared memory (max_actors) and the disk it would write
/// (keep_checkpoints, epochs). A run that fits beside them runs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_past_the_servers_memory_shared_memory_or_store_budget_is_refused_naming_the_limit() {
    let limits =
        praxis_coordinator::Limits { max_memory_bytes: 512 << 20, max_shm_bytes: 1 << 30, max_store_bytes: 1 << 30, ..Default::default() };
    let server = TestServer::start_with_limits("budget", limits).await;
    let mut client = server.client().await;
    let refused = async |client: &mut praxis_proto::grpc::control_client::ControlClient<tonic::transport::Channel>, spec| {
        let status = client.start_run(StartRunRequest { spec: Some(spec) }).await.unwrap_err();
        assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
        status.message().to_string()
    };
    let memory =
        refused(&mut client, praxis_proto::grpc::RunSpec { steps_per_epoch: 1 << 20, ..reach_spec("budget-mem", 1, 1, 2048) }).await;
    assert!(memory.starts_with(&format!("max_memory_bytes = {}: the run's learner would take about", 512 << 20)), "{memory}");
    assert!(memory.contains("steps_per_epoch = 1048576"), "{memory}");
    let shm = refused(&mut client, praxis_proto::grpc::RunSpec { max_actors: 64, ..reach_spec("budget-shm", 1, 1, 2048) }).await;
    assert!(shm.starts_with(&format!("max_shm_bytes = {}: the run's shared memory would take about", 1 << 30)), "{shm}");
    assert!(shm.contains("max_actors = 64"), "{shm}");
    let disk =
        refused(&mut client, praxis_proto::grpc::RunSpec { keep_checkpoints: 1000, ..reach_spec("budget-disk", 1, 100_000, 2048) }).await;
    assert!(disk.starts_with(&format!("max_store_bytes = {}: the run would write about", 1 << 30)), "{disk}");
    assert!(disk.contains("keep_checkpoints = 1000, epochs = 100000"), "{disk}");
    assert!(client.list_runs(ListRunsRequest {}).await.unwrap().into_inner().runs.is_empty(), "nothing was started");
    let fits = client.start_run(StartRunRequest { spec: Some(reach_spec("budget-ok", 1, 2, 2048)) }).await.expect("a run that fits");
    let (_, done) = watch_to_end(&mut client, &fits.into_inner().run_id, |_| {}).await;
    assert_eq!(done.state, RunState::Completed as i32);
    server.shutdown().await;
}
