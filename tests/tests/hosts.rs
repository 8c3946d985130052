//! Actor hosts over gRPC with real hosts: the learner's host and two actor hosts, each a
//! network namespace with its own address, joined by veth pairs that the test makes and
//! removes itself. Where namespaces cannot be made (not root, no iproute2) the test fails,
//! unless PRAXIS_SKIP_NETNS=1 says to skip it; the skip is reported.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::*;

/// `ip ARGS`, true when it succeeded.
fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

fn ip_or_panic(args: &[&str]) {
    let output = Command::new("ip").args(args).output().expect("ip (iproute2)");
    assert!(output.status.success(), "ip {args:?}: {}", String::from_utf8_lossy(&output.stderr));
}

/// Three namespaces: `l` (the learner's host) with a veth to each of `a` and `b`.
struct Hosts {
    namespaces: Vec<String>,
    /// The learner side's end of the link to host a (cut and restored by the test).
    link_a: String,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its veth ends (and so their peers).
        for ns in &self.namespaces {
            ip(&["netns", "del", ns]);
        }
    }
}

impl Hosts {
    /// Sets the namespaces up; `None` where they cannot be made and PRAXIS_SKIP_NETNS says
    /// to skip (a failure otherwise).
    fn create(tag: &str) -> Option<Self> {
        let names = [format!("pxl{tag}"), format!("pxa{tag}"), format!("pxb{tag}")];
        if !ip(&["netns", "add", &names[0]]) {
            cannot_run(
                "PRAXIS_SKIP_NETNS",
                "hosts::a_run_trains_through_two_hosts_survives_a_cut_link_and_takes_the_host_back",
                "network namespaces cannot be created (`ip netns add` needs root or CAP_SYS_ADMIN, and iproute2)",
            );
            return None;
        }
        let mut hosts = Self { namespaces: vec![names[0].clone()], link_a: format!("vla{tag}") };
        for ns in &names[1..] {
            ip_or_panic(&["netns", "add", ns]);
            hosts.namespaces.push(ns.clone());
        }
        for (i, (peer, side)) in [(&names[1], 'a'), (&names[2], 'b')].into_iter().enumerate() {
            let (near, far) = (format!("vl{side}{tag}"), format!("vh{side}{tag}"));
            ip_or_panic(&["link", "add", &near, "netns", &names[0], "type", "veth", "peer", "name", &far, "netns", peer]);
            let subnet = 1 + i;
            ip_or_panic(&["-n", &names[0], "addr", "add", &format!("10.231.{subnet}.1/24"), "dev", &near]);
            ip_or_panic(&["-n", peer, "addr", "add", &format!("10.231.{subnet}.2/24"), "dev", &far]);
            ip_or_panic(&["-n", &names[0], "link", "set", &near, "up"]);
            ip_or_panic(&["-n", peer, "link", "set", &far, "up"]);
        }
        for ns in &names {
            ip_or_panic(&["-n", ns, "link", "set", "lo", "up"]);
        }
        Some(hosts)
    }

    /// `praxis ARGS` inside namespace `index`.
    fn praxis(&self, index: usize, args: &[&str]) -> Command {
        let mut command = Command::new("ip");
        command.args(["netns", "exec", &self.namespaces[index], PRAXIS]).args(args);
        command
    }
}

/// Kills a child on drop (a failed assertion leaves no process behind).
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Rows of the run's metrics.csv: (epoch, env_steps, actor_reported_steps, actors/live,
/// total_env_steps, wire/wrong_version_accepted).
fn rows(run_dir: &Path) -> Vec<(u32, u64, u64, f64, u64, f64)> {
    let Ok(text) = std::fs::read_to_string(run_dir.join("metrics.csv")) else { return Vec::new() };
    let mut lines = text.lines();
    let Some(header) = lines.next() else { return Vec::new() };
    let column = |name: &str| header.split(',').position(|c| c == name).unwrap_or_else(|| panic!("metrics.csv has no {name}"));
    let (epoch, steps, reported, live) = (column("epoch"), column("env_steps"), column("actor_reported_steps"), column("actors/live"));
    let (total, wrong) = (column("total_env_steps"), column("wire/wrong_version_accepted"));
    let last = epoch.max(steps).max(reported).max(live).max(total).max(wrong);
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f.len() > last)
        .map(|f| {
            let n = |c: usize| f[c].parse::<f64>().unwrap();
            (n(epoch) as u32, n(steps) as u64, n(reported) as u64, n(live), n(total) as u64, n(wrong))
        })
        .collect()
}

/// Waits until an epoch after `after` has `live` actors; returns that epoch.
fn wait_for_fleet(run_dir: &Path, after: u32, live: f64, what: &str) -> u32 {
    let mut found = 0;
    wait_until(what, Duration::from_secs(120), || {
        found = rows(run_dir).iter().find(|r| r.0 > after && r.3 == live).map_or(0, |r| r.0);
        found > 0
    });
    found
}

#[test]
fn a_run_trains_through_two_hosts_survives_a_cut_link_and_takes_the_host_back() {
    let tag = format!("{:05}", std::process::id() % 100_000);
    let Some(hosts) = Hosts::create(&tag) else { return };
    let root = std::env::temp_dir().join(format!("praxis-hosts-{tag}"));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let token = "praxis-hosts-test-token-0123456789";
    let token_file = root.join("token");
    std::fs::write(&token_file, token).unwrap();
    let runs: PathBuf = root.join("runs");

    // The coordinator on every address of the learner's host.
    let mut serve = hosts
        .praxis(0, &["serve", "--bind", "0.0.0.0:0", "--runs-root", runs.to_str().unwrap(), "--token-file", token_file.to_str().unwrap()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let bound = served_address(&mut serve);
    let serve = Killed(serve);
    let port = bound.rsplit(':').next().unwrap().to_string();
    let local = format!("127.0.0.1:{port}");

    // A run with one actor of its own; the hosts join it and the fleet grows to three.
    let run_id = format!("hosts-{tag}");
    let run_dir = runs.join(&run_id);
    let epochs = 200;
    let mut train = hosts
        .praxis(0, &["train", "--server", &local, "--task", "reach", "--algo", "ppo", "--actors", "1", "--epochs", &epochs.to_string()])
        .args(["--run-id", &run_id])
        .env("PRAXIS_TOKEN", token)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let train_pid = train.id();
    wait_until("the run's first epoch", Duration::from_secs(60), || !rows(&run_dir).is_empty());
    let mut actor_hosts = Vec::new();
    for (index, (name, address)) in [(1, ("host-a", "10.231.1.1")), (2, ("host-b", "10.231.2.1"))] {
        // Each host dials the learner's host at its own link's address.
        let work = root.join(name);
        let child = hosts
            .praxis(index, &["host", "--coordinator", &format!("http://{address}:{port}"), "--actors", "1", "--name", name])
            .args(["--work-dir", work.to_str().unwrap()])
            .env("PRAXIS_TOKEN", token)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(root.join(format!("{name}.log"))).unwrap())
            .spawn()
            .unwrap();
        actor_hosts.push(Killed(child));
    }

    let joined = wait_for_fleet(&run_dir, 0, 3.0, "an epoch with both hosts' actors");
    // Cut host a's link on the learner's side: the coordinator hears nothing from it.
    ip_or_panic(&["-n", &hosts.namespaces[0], "link", "set", &hosts.link_a, "down"]);
    let cut_at = rows(&run_dir).last().unwrap().0;
    let without = wait_for_fleet(&run_dir, cut_at, 2.0, "an epoch without host a after its link went down");
    ip_or_panic(&["-n", &hosts.namespaces[0], "link", "set", &hosts.link_a, "up"]);
    let restored_at = rows(&run_dir).last().unwrap().0;
    let back = wait_for_fleet(&run_dir, restored_at, 3.0, "an epoch with host a back after its link came up");

    let status = wait_child(&mut train, "the run through the hosts", COMMAND_TIMEOUT);
    assert!(status.success(), "praxis train (pid {train_pid}) failed: {status}");
    let rows = rows(&run_dir);
    assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), (1..=epochs).collect::<Vec<_>>(), "every epoch once");
    // Steps add up in every epoch: the run's total grows by the epoch's accepted steps,
    // which are what the fleet's markers report — but in the epoch the host was lost in,
    // where its segments before the cut count and its marker never came. No segment of
    // another weight version was ever accepted, whichever path it took.
    let mut previous_total = 0;
    for &(epoch, steps, reported, _, total, wrong) in &rows {
        assert_eq!(total, previous_total + steps, "epoch {epoch}: total_env_steps");
        previous_total = total;
        assert_eq!(wrong, 0.0, "epoch {epoch}: segments of another version accepted");
        let lost_in = (cut_at..=without).contains(&epoch);
        assert!(
            steps > 0 && (steps == reported || lost_in && steps > reported),
            "epoch {epoch}: {steps} steps in segments, {reported} in markers"
        );
    }
    assert!(joined < without && without < back, "joined at {joined}, without host a at {without}, back at {back}");

    // The coordinator knows both hosts, what they relayed, and host a's second connection.
    let listed = hosts.praxis(0, &["hosts", "--server", &local]).env("PRAXIS_TOKEN", token).output_within(COMMAND_TIMEOUT);
    let listed = String::from_utf8_lossy(&listed.stdout).to_string();
    let host_line = |name: &str| listed.lines().find(|l| l.starts_with(&format!("host {name} "))).unwrap_or_else(|| panic!("{listed}"));
    let frames = |line: &str| line.split("frames ").nth(1).unwrap().split(' ').next().unwrap().parse::<u64>().unwrap();
    assert!(frames(host_line("host-a")) > 0 && frames(host_line("host-b")) > 0, "{listed}");
    assert!(host_line("host-a").contains("connections 2 "), "{listed}");
    assert!(host_line("host-b").contains("connections 1 "), "{listed}");
    // Every frame the real hosts sent was one the learner takes.
    assert!(host_line("host-a").contains("dropped 0") && host_line("host-b").contains("dropped 0"), "{listed}");
    drop(actor_hosts);
    drop(serve);
    let _ = std::fs::remove_dir_all(&root);
}

/// The live actors of an epoch (the learner's `actors/live`).
fn live(epoch: &praxis_proto::grpc::EpochMetrics) -> f64 {
    epoch.scalars.get("actors/live").copied().unwrap_or(0.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_host_is_listed_in_getrun_and_listhosts_and_scaled_on_its_own() {
    use praxis_proto::grpc::{ListHostsRequest, ScaleActorsRequest, StopRunRequest, WatchRunRequest};
    let server = TestServer::start("host-scale").await;
    let mut client = server.client().await;
    let spec = praxis_proto::grpc::RunSpec { max_actors: 6, ..reach_spec("host-scale", 1, 400, 2048) };
    let run_id = spec.run_id.clone();
    start(&mut client, spec).await;
    let work = server.runs_root.join("host");
    let host = tokio::process::Command::new(PRAXIS)
        .args(["host", "--coordinator", &server.addr.to_string(), "--actors", "2", "--name", "loop-host", "--run", &run_id, "--runs", "1"])
        .arg("--work-dir")
        .arg(&work)
        .stdout(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let mut stream = client.watch_run(WatchRunRequest { run_id: run_id.clone() }).await.unwrap().into_inner();
    // The host's two actors join at a boundary: the fleet is 3 and both ids are the host's.
    watch_until(&mut stream, "an epoch with the host's two actors", Duration::from_secs(120), |e| live(e) == 3.0).await;
    let status = wait_for_status(&mut client, &run_id, "GetRun listing the host", Duration::from_secs(30), |s| {
        s.hosts.first().is_some_and(|h| h.actor_ids == [1, 2] && h.frames_relayed > 0)
    })
    .await;
    assert_eq!((status.hosts.len(), status.hosts[0].name.as_str(), status.hosts[0].actors_offered), (1, "loop-host", 2));
    assert_eq!(status.spec.as_ref().unwrap().max_actors, 6);
    // A host that would take the fleet past the run's max_actors is refused, naming it.
    let channel = tonic::transport::Channel::from_shared(format!("http://{}", server.addr)).unwrap().connect().await.unwrap();
    let hello = praxis_proto::grpc::HostMessage {
        message: Some(praxis_proto::grpc::host_message::Message::Hello(praxis_proto::grpc::HostHello {
            name: "big-host".into(),
            actors: 4,
            build: praxis_coordinator::hosts::BUILD.into(),
            wire_version: u32::from(praxis_proto::WIRE_VERSION),
            run_id: run_id.clone(),
        })),
    };
    let refused = match praxis_proto::grpc::hosts_client::HostsClient::new(channel).join(tokio_stream::iter([hello])).await {
        Ok(response) => response.into_inner().message().await.unwrap_err(),
        Err(status) => status,
    };
    assert!(refused.code() == tonic::Code::ResourceExhausted && refused.message().contains("max_actors = 6"), "{refused:?}");
    let listed = client.list_hosts(ListHostsRequest {}).await.unwrap().into_inner().hosts;
    assert_eq!(
        listed.iter().map(|h| (h.name.as_str(), h.connected, h.run_id.as_str())).collect::<Vec<_>>(),
        [("loop-host", true, &*run_id)]
    );

    // Scaling one host: past what it offered, or a host that is not there, is refused.
    let scale = |actors: u32, host: &str| ScaleActorsRequest { run_id: run_id.clone(), actors, host: host.into() };
    let refused = client.scale_actors(scale(3, "loop-host")).await.unwrap_err();
    assert!(refused.code() == tonic::Code::InvalidArgument && refused.message().contains("offered 1..=2"), "{refused:?}");
    let refused = client.scale_actors(scale(1, "no-such-host")).await.unwrap_err();
    assert_eq!(refused.code(), tonic::Code::NotFound, "{refused:?}");
    client.scale_actors(scale(1, "loop-host")).await.unwrap();
    watch_until(&mut stream, "an epoch with one of the host's actors", Duration::from_secs(60), |e| live(e) == 2.0).await;
    wait_for_status(&mut client, &run_id, "the host running one actor", Duration::from_secs(30), |s| s.hosts[0].actor_ids == [1]).await;
    // The own actors scale as before, and the hosts' ids move up behind them.
    client.scale_actors(scale(2, "")).await.unwrap();
    watch_until(&mut stream, "an epoch with two own actors and the host's", Duration::from_secs(60), |e| live(e) == 3.0).await;
    wait_for_status(&mut client, &run_id, "the host's actor behind the own two", Duration::from_secs(30), |s| s.hosts[0].actor_ids == [2])
        .await;
    // The host's actor killed: the host reports it, the coordinator gives it a new
    // incarnation there, and the fleet is whole again.
    let host_pid = host.id().unwrap().to_string();
    // The host's children, as the kernel lists them (no procps needed).
    let children = std::fs::read_dir(format!("/proc/{host_pid}/task"))
        .unwrap()
        .flatten()
        .map(|task| std::fs::read_to_string(task.path().join("children")).unwrap_or_default())
        .collect::<String>();
    let actor: i32 = children.trim().parse().unwrap_or_else(|_| panic!("the host runs one actor process: children {children:?}"));
    // SAFETY: kill(2) of the host's child, alive as /proc just listed it.
    unsafe {
        libc::kill(actor, libc::SIGKILL);
    }
    let restarted = wait_for_status(&mut client, &run_id, "the host's actor restarted there", Duration::from_secs(30), |s| {
        s.events.iter().any(|e| e.starts_with("actor 2 of host loop-host exited: restarted there as incarnation"))
    })
    .await;
    // An epoch that ended after the restart (the one it died in lacks its marker).
    let after = restarted.epoch + 1;
    watch_until(&mut stream, "an epoch with the restarted actor", Duration::from_secs(60), |e| e.epoch > after && live(e) == 3.0).await;
    client.stop_run(StopRunRequest { run_id: run_id.clone() }).await.unwrap();
    // Its one run ended, the host cleans up and exits: nothing of the run is left in
    // shared memory (its own instance's files, the killed actor's among them).
    let mut host = host;
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = host.try_wait().unwrap() {
            break status;
        }
        assert!(std::time::Instant::now() < deadline, "the host did not exit within 60 s of its one run's end");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(status.success(), "the host exited with {status}");
    server.shutdown().await;
    // Every launch's files of the run id: the coordinator's and the host's instance.
    let left = praxis_proto::services::all_run_files(&run_id);
    assert!(left.is_empty(), "the run's shared memory is left: {left:?}");
}
