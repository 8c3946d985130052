//! A client nobody here wrote: Python `grpcio`, with stubs generated from `proto/` by
//! `grpc_tools.protoc` (both installed by `.ci/run`), starts, watches and stops runs on a
//! real `praxis serve`; Python's official reflection client (`grpcio-reflection`, which
//! speaks `grpc.reflection.v1alpha` only) discovers the API.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{COMMAND_TIMEOUT, OutputWithin, serve_locally, wait_child};

const CLIENT: &str = r#"
import sys
import grpc
sys.path.insert(0, sys.argv[1])
from praxis.v1 import control_pb2 as pb, control_pb2_grpc as rpc

channel = grpc.insecure_channel(sys.argv[2])
control = rpc.ControlStub(channel)
spec = pb.RunSpec(task="reach", algo="ppo", actors=1, epochs=2, steps_per_epoch=512, run_id="py-" + sys.argv[3])
status = control.StartRun(pb.StartRunRequest(spec=spec))
assert status.state == pb.RUN_STATE_RUNNING, status
epochs = []
final = None
for event in control.WatchRun(pb.WatchRunRequest(run_id=status.run_id)):
    if event.HasField("epoch"):
        epochs.append(event.epoch.epoch)
        assert event.epoch.env_steps == event.epoch.actor_reported_steps
    elif event.state.state != pb.RUN_STATE_RUNNING:
        final = event.state
assert epochs == [1, 2], epochs
assert final is not None and final.state == pb.RUN_STATE_COMPLETED, final

long = control.StartRun(pb.StartRunRequest(spec=pb.RunSpec(task="reach", actors=1, epochs=100000, run_id="py-long-" + sys.argv[3])))
stopped = control.StopRun(pb.StopRunRequest(run_id=long.run_id))
assert stopped.state == pb.RUN_STATE_STOPPED, stopped
assert all(not p.alive for p in stopped.processes), stopped.processes

try:
    control.StartRun(pb.StartRunRequest(spec=pb.RunSpec(task="reach", ppo=pb.PpoOverrides(clip=5.0))))
    raise SystemExit("a bad clip was accepted")
except grpc.RpcError as e:
    assert e.code() == grpc.StatusCode.INVALID_ARGUMENT and "ppo.clip" in e.details(), e
runs = {r.run_id for r in control.ListRuns(pb.ListRunsRequest()).runs}
assert {status.run_id, long.run_id} <= runs, runs
print("python client ok")
"#;

#[test]
fn a_python_grpcio_client_starts_watches_and_stops_runs() {
    let root = std::env::temp_dir().join(format!("praxis-py-{}", std::process::id()));
    let stubs = root.join("stubs");
    std::fs::create_dir_all(&stubs).unwrap();
    let proto = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto");
    let generated = Command::new("python3")
        .args(["-m", "grpc_tools.protoc", "-I"])
        .arg(&proto)
        .arg(format!("--python_out={}", stubs.display()))
        .arg(format!("--grpc_python_out={}", stubs.display()))
        .arg(proto.join("praxis/v1/control.proto"))
        .output_within(COMMAND_TIMEOUT);
    assert!(generated.status.success(), "stub generation failed: {}", String::from_utf8_lossy(&generated.stderr));

    let (mut server, address) = serve_locally(&root.join("runs"));
    let output = Command::new("python3")
        .args(["-c", CLIENT])
        .arg(&stubs)
        .arg(&address)
        .arg(std::process::id().to_string())
        .output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    // SAFETY: SIGINT to the server child: it stops its runs and exits.
    unsafe { libc::kill(server.id() as libc::pid_t, libc::SIGINT) };
    assert!(wait_child(&mut server, "praxis serve", std::time::Duration::from_secs(60)).success());
    assert!(output.status.success() && text.contains("python client ok"), "{text}");
    let _ = std::fs::remove_dir_all(root);
}

const REFLECTION_CLIENT: &str = r#"
import sys
import grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase
from google.protobuf.descriptor_pool import DescriptorPool

channel = grpc.insecure_channel(sys.argv[1])
database = ProtoReflectionDescriptorDatabase(channel)
services = set(database.get_services())
assert "praxis.v1.Control" in services, services
control = DescriptorPool(database).FindServiceByName("praxis.v1.Control")
methods = {m.name for m in control.methods}
assert {"StartRun", "WatchRun", "StopRun", "ResumeRun", "ScaleActors", "Evaluate", "Checkpoint"} <= methods, methods
start = control.FindMethodByName("StartRun")
assert start.input_type.full_name == "praxis.v1.StartRunRequest", start.input_type.full_name
assert "learner_threads" in start.input_type.fields_by_name["spec"].message_type.fields_by_name, "RunSpec resolved field by field"
print("reflection v1alpha ok:", sorted(services))
"#;

#[test]
fn pythons_grpcio_reflection_client_discovers_the_api_over_v1alpha() {
    let root = std::env::temp_dir().join(format!("praxis-py-reflection-{}", std::process::id()));
    let (mut server, address) = serve_locally(&root.join("runs"));
    let output = Command::new("python3").args(["-c", REFLECTION_CLIENT]).arg(&address).output_within(COMMAND_TIMEOUT);
    let text = format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    // SAFETY: SIGINT to the server child: it stops and exits.
    unsafe { libc::kill(server.id() as libc::pid_t, libc::SIGINT) };
    assert!(wait_child(&mut server, "praxis serve", std::time::Duration::from_secs(60)).success());
    assert!(output.status.success() && text.contains("reflection v1alpha ok"), "{text}");
    let _ = std::fs::remove_dir_all(root);
}
