//! `praxis bench`: the system benchmarks of BENCHMARKS.md. Each prints a table and one
//! JSON line per figure, with the machine it ran on. Figures that matter are ratios
//! measured in one run; absolute numbers are reported beside them.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use iceoryx2::prelude::*;
use praxis_proto::frame::SegmentLayout;
use praxis_proto::grpc::transport_bench_client::TransportBenchClient;
use praxis_proto::grpc::transport_bench_server::{TransportBench, TransportBenchServer};
use praxis_proto::grpc::{BenchChunk, BenchSummary};
use serde_json::json;

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// Segment publish→receive latency (p50/p99) and MB/s: iceoryx2 between two
    /// processes, an in-process channel, tonic streaming over loopback; same payloads.
    Transport {
        /// Paced samples per transport and payload for the latency figures.
        #[arg(long, default_value_t = 5000)]
        latency_samples: usize,
        /// Megabytes per transport and payload for the throughput figure.
        #[arg(long, default_value_t = 200)]
        throughput_mb: usize,
    },
    /// Collection steps/s with 1 … N actors through the real runtime, the efficiency
    /// E(N) = thr(N) / (N · thr(1)), and the end-to-end training rate (env steps/s over
    /// whole epochs, the update included) with the share of the epoch actors wait.
    Scaling {
        #[arg(long, default_value = "reach")]
        task: praxis_proto::config::Task,
        /// Algorithm [default: dsr for tasks with demonstrations (skills made or reused from
        /// the task's dataset), ppo for reach].
        #[arg(long)]
        algo: Option<praxis_proto::config::Algo>,
        /// Largest actor count (default: available cores).
        #[arg(long)]
        max_actors: Option<u32>,
        /// Env steps each actor collects per epoch.
        #[arg(long, default_value_t = 32768)]
        steps_per_actor: u64,
        /// Epochs per point; the first is discarded as warm-up.
        #[arg(long, default_value_t = 3)]
        epochs: u32,
    },
    /// Actors local against actors behind the host relay (`praxis host` on loopback): the
    /// same run twice on an in-process coordinator, once with every actor its own, once
    /// with `--relayed` of them on a host; collection and training steps/s and the
    /// collection seconds per epoch, over the epochs the whole fleet contributes to.
    Hosts {
        #[arg(long, default_value = "reach")]
        task: praxis_proto::config::Task,
        /// Algorithm [default: dsr for tasks with demonstrations, ppo for reach].
        #[arg(long)]
        algo: Option<praxis_proto::config::Algo>,
        /// Actors behind the relay (the run keeps one of its own besides).
        #[arg(long, default_value_t = 1)]
        relayed: u32,
        /// Env steps each actor collects per epoch.
        #[arg(long, default_value_t = 8192)]
        steps_per_actor: u64,
        #[arg(long, default_value_t = 12)]
        epochs: u32,
    },
    /// Env steps/s on one core: physics only, physics + observation, and with batched
    /// inference of the policy a `dsr` actor runs (built from a real skills file) at K
    /// envs; µs breakdown per step.
    Sim {
        /// One manipulation task, or all four when omitted.
        #[arg(long)]
        task: Option<praxis_proto::config::Task>,
        #[arg(long, default_value = "source")]
        variant: praxis_proto::config::Variant,
        /// Env steps per figure.
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
    },
    /// Epoch wall time of one run with N concurrent WatchRun streams against none
    /// (A–B–A: baseline, watched, baseline again, one process each on the same machine).
    Watchers {
        #[arg(long, default_value_t = 100)]
        watchers: usize,
        #[arg(long, default_value_t = 25)]
        epochs: u32,
        #[arg(long, default_value_t = 4096)]
        steps_per_epoch: u64,
    },
    /// Success rate of several algos × seeds at equal env steps: a table (mean ± spread)
    /// and one plot with every algo's curve.
    Learn(crate::learn_bench::LearnArgs),
    /// Arms trained on each task's source variant, evaluated there and zero-shot on the
    /// downstream variant (the HiPPO paper's Table 1).
    Transfer(crate::learn_bench::TransferArgs),
    /// Samples/s of each phase of the epoch update (high-level PPO, residual PPO, RND).
    Learner(crate::learn_bench::LearnerBenchArgs),
    /// One run under a seeded fault schedule (actors killed and stopped, the learner and
    /// the coordinator killed and the run resumed, scaling), then what it lost: one JSON line.
    Chaos(crate::chaos::ChaosArgs),
    /// The subscriber side of the iceoryx2 transport benchmark (launched by it).
    #[command(hide = true)]
    TransportPeer {
        #[arg(long)]
        instance: String,
    },
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        BenchWhat::Transport { latency_samples, throughput_mb } => transport(latency_samples, throughput_mb),
        BenchWhat::Scaling { task, algo, max_actors, steps_per_actor, epochs } => scaling(task, algo, max_actors, steps_per_actor, epochs),
        BenchWhat::TransportPeer { instance } => transport_peer(&instance),
        BenchWhat::Hosts { task, algo, relayed, steps_per_actor, epochs } => hosts(task, algo, relayed, steps_per_actor, epochs),
        BenchWhat::Sim { task, variant, steps } => sim(task, variant, steps),
        BenchWhat::Learn(args) => crate::learn_bench::learn(args),
        BenchWhat::Transfer(args) => crate::learn_bench::transfer(args),
        BenchWhat::Watchers { watchers: n, epochs, steps_per_epoch } => watchers(n, epochs, steps_per_epoch),
        BenchWhat::Learner(args) => crate::learn_bench::learner_bench(args),
        BenchWhat::Chaos(args) => crate::chaos::chaos(args),
    }
}

/// CLOCK_MONOTONIC in nanoseconds: one clock for every process of the machine.
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[index] as f64 / 1000.0
}

/// What one transport measured for one payload size.
struct TransportFigure {
    transport: &'static str,
    payload_bytes: usize,
    latencies_ns: Vec<u64>,
    throughput_mb_s: f64,
}

/// Payload layout shared by every transport: `sent_ns u64 | phase u8 | filler`.
/// Phase 0 = latency sample, 1 = throughput sample, 2 = end.
fn stamp(payload: &mut [u8], phase: u8) {
    payload[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
    payload[8] = phase;
}

fn read_stamp(payload: &[u8]) -> (u64, u8) {
    (u64::from_le_bytes(payload[..8].try_into().expect("payloads are at least 9 bytes")), payload[8])
}

/// Spins until `duration` has passed (sleeping would measure the scheduler, not the transport).
fn pace(duration: Duration) {
    let until = Instant::now() + duration;
    while Instant::now() < until {
        std::hint::spin_loop();
    }
}

const PACE: Duration = Duration::from_micros(50);

fn bench_service_name(instance: &str) -> String {
    format!("praxis/bench-{instance}/transport")
}

/// iceoryx2 publisher here, subscriber in a child process (`bench transport-peer`).
fn iceoryx2_figure(payload_bytes: usize, latency_samples: usize, throughput_samples: usize) -> anyhow::Result<TransportFigure> {
    let instance = format!("t{}-{payload_bytes}", std::process::id());
    let node = praxis_proto::services::create_node(&format!("bench-{instance}"), None).map_err(anyhow::Error::msg)?;
    let service = node
        .service_builder(&ServiceName::new(&bench_service_name(&instance)).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(1)
        .subscriber_max_buffer_size(1024)
        .enable_safe_overflow(false)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(payload_bytes)
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let exe = std::env::current_exe()?;
    let mut peer = std::process::Command::new(exe)
        .args(["bench", "transport-peer", "--instance", &instance])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting the transport peer")?;
    let started = Instant::now();
    while service.dynamic_config().number_of_subscribers() == 0 {
        if started.elapsed() > Duration::from_secs(20) {
            let _ = peer.kill();
            bail!("the transport peer did not subscribe");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut payload = vec![0u8; payload_bytes];
    let mut send = |phase: u8| -> anyhow::Result<()> {
        let sample = publisher.loan_slice_uninit(payload_bytes).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        stamp(&mut payload, phase);
        sample.write_from_slice(&payload).send().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        Ok(())
    };
    for _ in 0..latency_samples {
        send(0)?;
        pace(PACE);
    }
    for _ in 0..throughput_samples {
        send(1)?;
    }
    send(2)?;
    let output = peer.wait_with_output()?;
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).context("reading the transport peer's summary")?;
    let latencies_ns: Vec<u64> = serde_json::from_value(summary["latencies_ns"].clone())?;
    let bytes = summary["throughput_bytes"].as_f64().unwrap_or(0.0);
    let seconds = summary["throughput_s"].as_f64().unwrap_or(f64::NAN);
    Ok(TransportFigure { transport: "iceoryx2", payload_bytes, latencies_ns, throughput_mb_s: bytes / seconds / 1e6 })
}

/// The subscriber process of the iceoryx2 figure: busy-polls, then prints its summary.
fn transport_peer(instance: &str) -> anyhow::Result<()> {
    let node = praxis_proto::services::create_node(&format!("bench-{instance}"), None).map_err(anyhow::Error::msg)?;
    let service = node
        .service_builder(&ServiceName::new(&bench_service_name(instance)).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .publish_subscribe::<[u8]>()
        .open()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let subscriber = service.subscriber_builder().buffer_size(1024).create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut latencies_ns = Vec::new();
    let (mut bytes, mut first, mut last) = (0u64, 0u64, 0u64);
    loop {
        let Some(sample) = subscriber.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? else {
            std::hint::spin_loop();
            continue;
        };
        let now = monotonic_ns();
        let (sent, phase) = read_stamp(sample.payload());
        match phase {
            0 => latencies_ns.push(now.saturating_sub(sent)),
            1 => {
                if bytes == 0 {
                    first = sent;
                }
                bytes += sample.payload().len() as u64;
                last = now;
            }
            _ => break,
        }
    }
    println!("{}", json!({"latencies_ns": latencies_ns, "throughput_bytes": bytes, "throughput_s": (last - first) as f64 / 1e9}));
    Ok(())
}

/// A bounded std channel between two threads, moving owned buffers.
fn channel_figure(payload_bytes: usize, latency_samples: usize, throughput_samples: usize) -> TransportFigure {
    let (sender, receiver) = std::sync::mpsc::sync_channel::<Vec<u8>>(1024);
    let consumer = std::thread::spawn(move || {
        let mut latencies_ns = Vec::new();
        let (mut bytes, mut first, mut last) = (0u64, 0u64, 0u64);
        while let Ok(payload) = receiver.recv() {
            let now = monotonic_ns();
            let (sent, phase) = read_stamp(&payload);
            match phase {
                0 => latencies_ns.push(now.saturating_sub(sent)),
                1 => {
                    if bytes == 0 {
                        first = sent;
                    }
                    bytes += payload.len() as u64;
                    last = now;
                }
                _ => break,
            }
        }
        (latencies_ns, bytes as f64 / ((last - first) as f64 / 1e9) / 1e6)
    });
    let template = vec![0u8; payload_bytes];
    let send = |phase: u8| {
        let mut payload = template.clone();
        stamp(&mut payload, phase);
        sender.send(payload).expect("the consumer should be alive");
    };
    for _ in 0..latency_samples {
        send(0);
        pace(PACE);
    }
    for _ in 0..throughput_samples {
        send(1);
    }
    send(2);
    let (latencies_ns, throughput_mb_s) = consumer.join().expect("the consumer thread should not panic");
    TransportFigure { transport: "channel", payload_bytes, latencies_ns, throughput_mb_s }
}

#[derive(Default)]
struct BenchServer;

#[tonic::async_trait]
impl TransportBench for BenchServer {
    async fn stream(&self, request: tonic::Request<tonic::Streaming<BenchChunk>>) -> Result<tonic::Response<BenchSummary>, tonic::Status> {
        let mut stream = request.into_inner();
        let mut summary = BenchSummary::default();
        while let Some(chunk) = stream.message().await? {
            let now = monotonic_ns();
            if chunk.phase == 0 {
                summary.latencies_ns.push(now.saturating_sub(chunk.sent_ns));
            } else {
                if summary.throughput_bytes == 0 {
                    summary.first_ns = chunk.sent_ns;
                }
                summary.throughput_bytes += chunk.payload.len() as u64;
                summary.last_ns = now;
            }
        }
        Ok(tonic::Response::new(summary))
    }
}

/// HTTP/2 flow-control windows for the tonic figure: the 64 KiB default throttles a
/// stream to a window per round trip; a bulk-transfer user raises it.
const WINDOW: u32 = 8 << 20;

/// tonic client streaming over 127.0.0.1 TCP, server and client in this process.
fn tonic_figure(payload_bytes: usize, latency_samples: usize, throughput_samples: usize) -> anyhow::Result<TransportFigure> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let server = tokio::spawn(
            tonic::transport::Server::builder()
                .initial_stream_window_size(WINDOW)
                .initial_connection_window_size(WINDOW)
                .add_service(TransportBenchServer::new(BenchServer).max_decoding_message_size(64 << 20))
                .serve_with_incoming(tokio_stream::wrappers::TcpListenerStream::new(listener)),
        );
        let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))?
            .initial_stream_window_size(WINDOW)
            .initial_connection_window_size(WINDOW)
            .connect()
            .await?;
        let mut client = TransportBenchClient::new(channel).max_encoding_message_size(64 << 20);
        let (sender, receiver) = tokio::sync::mpsc::channel::<BenchChunk>(1024);
        let producer = tokio::spawn(async move {
            let payload = vec![0u8; payload_bytes];
            for _ in 0..latency_samples {
                let _ = sender.send(BenchChunk { sent_ns: monotonic_ns(), phase: 0, payload: payload.clone() }).await;
                tokio::task::yield_now().await;
                pace(PACE);
            }
            for _ in 0..throughput_samples {
                let _ = sender.send(BenchChunk { sent_ns: monotonic_ns(), phase: 1, payload: payload.clone() }).await;
            }
        });
        let summary = client.stream(tokio_stream::wrappers::ReceiverStream::new(receiver)).await?.into_inner();
        producer.await?;
        server.abort();
        let seconds = (summary.last_ns - summary.first_ns) as f64 / 1e9;
        Ok(TransportFigure {
            transport: "tonic",
            payload_bytes,
            latencies_ns: summary.latencies_ns,
            throughput_mb_s: summary.throughput_bytes as f64 / seconds / 1e6,
        })
    })
}

fn transport(latency_samples: usize, throughput_mb: usize) -> anyhow::Result<()> {
    let machine = crate::machine::machine();
    println!("praxis bench transport on {} cores, {}", machine["cores"], machine["cpu"].as_str().unwrap_or(""));
    let segment = SegmentLayout { obs_dim: 12, act_dim: 4, aux_dim: 0 }.payload_bytes(16);
    println!("payloads: one reach segment of 16 steps ({segment} B) and 16 KiB; latency paced every {} µs", PACE.as_micros());
    println!("{:<10} {:>9} {:>10} {:>10} {:>10}", "transport", "bytes", "p50 µs", "p99 µs", "MB/s");
    let mut figures = Vec::new();
    for payload_bytes in [segment, 16 * 1024] {
        let throughput_samples = (throughput_mb << 20) / payload_bytes;
        figures.push(iceoryx2_figure(payload_bytes, latency_samples, throughput_samples)?);
        figures.push(channel_figure(payload_bytes, latency_samples, throughput_samples));
        figures.push(tonic_figure(payload_bytes, latency_samples, throughput_samples)?);
    }
    for figure in &mut figures {
        figure.latencies_ns.sort_unstable();
        let (p50, p99) = (percentile(&figure.latencies_ns, 0.5), percentile(&figure.latencies_ns, 0.99));
        println!("{:<10} {:>9} {:>10.1} {:>10.1} {:>10.0}", figure.transport, figure.payload_bytes, p50, p99, figure.throughput_mb_s);
    }
    for figure in &figures {
        let (p50, p99) = (percentile(&figure.latencies_ns, 0.5), percentile(&figure.latencies_ns, 0.99));
        let reference = figures.iter().find(|f| f.transport == "tonic" && f.payload_bytes == figure.payload_bytes).expect("tonic ran");
        println!(
            "{}",
            json!({
                "bench": "transport", "transport": figure.transport, "payload_bytes": figure.payload_bytes,
                "p50_us": p50, "p99_us": p99, "mb_per_s": figure.throughput_mb_s,
                "throughput_vs_tonic": figure.throughput_mb_s / reference.throughput_mb_s,
                "machine": machine,
            })
        );
    }
    Ok(())
}

fn scaling(
    task: praxis_proto::config::Task,
    algo: Option<praxis_proto::config::Algo>,
    max_actors: Option<u32>,
    steps_per_actor: u64,
    epochs: u32,
) -> anyhow::Result<()> {
    if epochs < 2 {
        bail!("--epochs {epochs}: at least 2 (the first is warm-up)");
    }
    let bench = BenchRun::resolve(task, algo)?;
    let algo = bench.algo;
    let machine = crate::machine::machine();
    let max_actors = max_actors.unwrap_or_else(praxis_coordinator::spec::available_cores).max(1);
    println!("praxis bench scaling --task {task} --algo {algo} on {} cores, {}", machine["cores"], machine["cpu"].as_str().unwrap_or(""));
    println!("{:<7} {:>14} {:>11} {:>15} {:>6} {:>9}", "actors", "collect st/s", "efficiency", "train steps/s", "idle", "update_s");
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let exe = std::env::current_exe()?;
    let runs_root = std::env::temp_dir().join(format!("praxis-bench-scaling-{}", std::process::id()));
    let mut single = None;
    for actors in 1..=max_actors {
        let spec =
            bench.spec(actors, epochs, steps_per_actor * u64::from(actors), format!("bench-scaling-{}-{actors}", std::process::id()));
        let epochs_seen = runtime.block_on(crate::client::run_to_end(exe.clone(), runs_root.clone(), spec))?;
        let measured: Vec<f64> = epochs_seen.iter().skip(1).filter_map(|e| e.scalars.get("charts/sps").copied()).collect();
        if measured.is_empty() {
            bail!("the scaling run with {actors} actors reported no epochs");
        }
        let mean_of = |key: &str| {
            let values: Vec<f64> = epochs_seen.iter().skip(1).filter_map(|e| e.scalars.get(key).copied()).collect();
            values.iter().sum::<f64>() / values.len().max(1) as f64
        };
        let throughput = measured.iter().sum::<f64>() / measured.len() as f64;
        let single_throughput = *single.get_or_insert(throughput);
        let efficiency = throughput / (f64::from(actors) * single_throughput);
        let (train, idle, update) = (mean_of("charts/sps_train"), mean_of("time/actor_idle_frac"), mean_of("time/update_s"));
        println!("{actors:<7} {throughput:>14.0} {efficiency:>11.2} {train:>15.0} {idle:>6.2} {update:>9.3}");
        println!(
            "{}",
            json!({"bench": "scaling", "task": task.to_string(), "algo": algo.to_string(), "actors": actors, "steps_per_s": throughput,
                   "efficiency": efficiency, "train_steps_per_s": train, "actor_idle_frac": idle, "update_s": update, "machine": machine})
        );
    }
    let _ = std::fs::remove_dir_all(runs_root);
    Ok(())
}

/// The task and algorithm of a runtime benchmark, with the skills file the algorithm needs
/// (made or reused from the task's dataset) and the variant it trains on.
struct BenchRun {
    task: praxis_proto::config::Task,
    algo: praxis_proto::config::Algo,
    skills: String,
}

impl BenchRun {
    /// `algo`, or dsr for tasks with demonstrations and ppo for reach.
    fn resolve(task: praxis_proto::config::Task, algo: Option<praxis_proto::config::Algo>) -> anyhow::Result<Self> {
        use praxis_proto::config::Algo;
        let algo = algo.unwrap_or(if task.info().dataset.is_some() { Algo::Dsr } else { Algo::Ppo });
        let skills = if algo.needs_skills(praxis_proto::config::HippoConfig::default().latents) {
            crate::pretrain::skills_for(task, None, algo)?
        } else {
            String::new()
        };
        Ok(Self { task, algo, skills })
    }

    fn spec(&self, actors: u32, epochs: u32, steps_per_epoch: u64, run_id: String) -> praxis_proto::grpc::RunSpec {
        praxis_proto::grpc::RunSpec {
            task: self.task.to_string(),
            algo: self.algo.to_string(),
            variant: if self.algo.is_hierarchical() { "downstream" } else { "" }.into(),
            skills: self.skills.clone(),
            actors,
            epochs,
            steps_per_epoch,
            run_id,
            ..Default::default()
        }
    }
}

/// Means over the epochs of `seen` in which `fleet` actors were live, the first of them
/// left out (warm-up): collection steps/s, training steps/s, collection seconds.
fn fleet_means(seen: &[praxis_proto::grpc::EpochMetrics], fleet: u32) -> Option<(f64, f64, f64, usize)> {
    let full: Vec<_> = seen.iter().filter(|e| e.scalars.get("actors/live").copied() == Some(f64::from(fleet))).skip(1).collect();
    if full.is_empty() {
        return None;
    }
    let mean = |key: &str| full.iter().filter_map(|e| e.scalars.get(key).copied()).sum::<f64>() / full.len() as f64;
    Some((mean("charts/sps"), mean("charts/sps_train"), mean("time/collect_s"), full.len()))
}

fn hosts(
    task: praxis_proto::config::Task,
    algo: Option<praxis_proto::config::Algo>,
    relayed: u32,
    steps_per_actor: u64,
    epochs: u32,
) -> anyhow::Result<()> {
    if relayed == 0 || epochs < 4 {
        bail!("--relayed {relayed} --epochs {epochs}: at least one relayed actor and 4 epochs");
    }
    let bench = BenchRun::resolve(task, algo)?;
    let algo = bench.algo;
    let machine = crate::machine::machine();
    let fleet = relayed + 1;
    println!(
        "praxis bench hosts --task {task} --algo {algo}: {fleet} actors, {relayed} of them local or behind the relay on loopback; {} cores, {}",
        machine["cores"],
        machine["cpu"].as_str().unwrap_or("")
    );
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let exe = std::env::current_exe()?;
    let root = std::env::temp_dir().join(format!("praxis-bench-hosts-{}", std::process::id()));
    let spec = |actors: u32, name: &str| {
        bench.spec(actors, epochs, steps_per_actor * u64::from(fleet), format!("bench-hosts-{}-{name}", std::process::id()))
    };
    let result: anyhow::Result<_> = runtime.block_on(async {
        let server = crate::client::InProcessServer::start(exe.clone(), root.join("runs")).await?;
        let address = server.addr.to_string();
        let measured = async {
            let local = crate::client::watch_to_end(&address, spec(fleet, "local")).await?;
            let relayed_spec = spec(1, "relayed");
            let mut host = tokio::process::Command::new(&exe)
                .args(["host", "--coordinator", &address, "--name", "bench-host", "--runs", "1", "--run", &relayed_spec.run_id])
                .args(["--actors", &relayed.to_string()])
                .arg("--work-dir")
                .arg(root.join("host"))
                .stdout(std::process::Stdio::null())
                .stderr(std::fs::File::create(std::env::temp_dir().join(format!("praxis-bench-host-{}.log", std::process::id())))?)
                .kill_on_drop(true)
                .spawn()?;
            let through = crate::client::watch_to_end(&address, relayed_spec).await?;
            let _ = tokio::time::timeout(std::time::Duration::from_secs(10), host.wait()).await;
            anyhow::Ok((local, through))
        }
        .await;
        server.shutdown().await;
        measured
    });
    let _ = std::fs::remove_dir_all(&root);
    let (local, through) = result?;
    let local = fleet_means(&local, fleet).context("the local run had no epoch with its whole fleet after the first")?;
    let through =
        fleet_means(&through, fleet).context("the relayed run had no epoch with the host's actors after the first (did the host join?)")?;
    println!("{:<22} {:>14} {:>15} {:>11} {:>7}", "actors", "collect st/s", "train steps/s", "collect_s", "epochs");
    for (what, (sps, train, collect, n)) in [("all local", local), (&*format!("{relayed} behind the relay"), through)] {
        println!("{what:<22} {sps:>14.0} {train:>15.0} {collect:>11.3} {n:>7}");
    }
    println!(
        "relay/local: collection {:.2}x, training {:.2}x, {:+.1} ms collection per epoch",
        through.0 / local.0,
        through.1 / local.1,
        (through.2 - local.2) * 1000.0
    );
    println!(
        "{}",
        json!({"bench": "hosts", "task": task.to_string(), "algo": algo.to_string(), "fleet": fleet, "relayed": relayed,
               "local_steps_per_s": local.0, "relayed_steps_per_s": through.0, "local_train_steps_per_s": local.1,
               "relayed_train_steps_per_s": through.1, "collect_ratio": through.0 / local.0, "train_ratio": through.1 / local.1,
               "collect_overhead_s": through.2 - local.2, "machine": machine})
    );
    Ok(())
}

/// One reach run on an in-process coordinator with `watchers` extra WatchRun streams;
/// returns the mean wall time between epoch events (after the first, a warm-up).
async fn watched_run(
    exe: std::path::PathBuf,
    runs_root: std::path::PathBuf,
    watchers: usize,
    epochs: u32,
    steps: u64,
    tag: &str,
) -> anyhow::Result<f64> {
    use praxis_proto::grpc::{RunSpec, StartRunRequest, WatchRunRequest, run_event};
    let server = crate::client::InProcessServer::start(exe, runs_root).await?;
    let result = async {
        let address = server.addr.to_string();
        let mut client = crate::client::connect(&address).await?;
        let spec = RunSpec {
            task: "reach".into(),
            actors: 0,
            epochs,
            steps_per_epoch: steps,
            run_id: format!("bench-watch-{tag}-{}", std::process::id()),
            ..Default::default()
        };
        let status = client.start_run(StartRunRequest { spec: Some(spec) }).await?.into_inner();
        let mut tasks = Vec::new();
        for _ in 0..watchers {
            let address = address.clone();
            let run_id = status.run_id.clone();
            tasks.push(tokio::spawn(async move {
                let mut client = crate::client::connect(&address).await?;
                let mut stream = client.watch_run(WatchRunRequest { run_id }).await?.into_inner();
                let mut events = 0u64;
                while stream.message().await?.is_some() {
                    events += 1;
                }
                anyhow::Ok(events)
            }));
        }
        let mut stream = client.watch_run(WatchRunRequest { run_id: status.run_id.clone() }).await?.into_inner();
        let mut stamps = Vec::new();
        while let Some(event) = stream.message().await? {
            if let Some(run_event::Event::Epoch(_)) = event.event {
                stamps.push(Instant::now());
            }
        }
        for task in tasks {
            let events = task.await??;
            if events < u64::from(epochs) {
                bail!("a watcher saw {events} events of {epochs} epochs");
            }
        }
        if stamps.len() < 3 {
            bail!("the run finished {} epochs", stamps.len());
        }
        let spans: Vec<f64> = stamps.windows(2).skip(1).map(|w| (w[1] - w[0]).as_secs_f64()).collect();
        Ok(spans.iter().sum::<f64>() / spans.len() as f64)
    }
    .await;
    server.shutdown().await;
    result
}

fn watchers(n: usize, epochs: u32, steps: u64) -> anyhow::Result<()> {
    if epochs < 3 {
        bail!("--epochs {epochs}: at least 3");
    }
    let machine = crate::machine::machine();
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let exe = std::env::current_exe()?;
    let runs_root = std::env::temp_dir().join(format!("praxis-bench-watchers-{}", std::process::id()));
    let base1 = runtime.block_on(watched_run(exe.clone(), runs_root.clone(), 0, epochs, steps, "a"))?;
    let watched = runtime.block_on(watched_run(exe.clone(), runs_root.clone(), n, epochs, steps, "b"))?;
    let base2 = runtime.block_on(watched_run(exe, runs_root.clone(), 0, epochs, steps, "c"))?;
    let baseline = (base1 + base2) / 2.0;
    println!(
        "praxis bench watchers: reach, {epochs} epochs of {steps} steps, on {} cores, {}",
        machine["cores"],
        machine["cpu"].as_str().unwrap_or("")
    );
    println!(
        "epoch wall time: baseline {:.1} ms / {:.1} ms, with {n} watchers {:.1} ms: ratio {:.3}",
        1e3 * base1,
        1e3 * base2,
        1e3 * watched,
        watched / baseline
    );
    println!(
        "{}",
        json!({"bench": "watchers", "watchers": n, "epoch_s_baseline": baseline, "epoch_s_watched": watched, "ratio": watched / baseline, "machine": machine})
    );
    let _ = std::fs::remove_dir_all(runs_root);
    Ok(())
}

/// The policy an actor of a `dsr` run of `kind` runs at its first version: the real
/// learner builds it from a real skills file (made or reused by `praxis pretrain`'s cache)
/// and it is loaded from the weight blob exactly as an actor loads it.
fn dsr_actor_policy(
    kind: praxis_actor::tasks::TaskKind,
    variant: praxis_proto::config::Variant,
) -> anyhow::Result<(praxis_policy::hier::HierActor, praxis_policy::norm::ObsNormaliser, usize)> {
    use praxis_learner::algo::Algorithm;
    use praxis_policy::checkpoint::Policy;
    let skills = crate::pretrain::skills_for(kind.task(), None, praxis_proto::config::Algo::Dsr)?;
    let file = praxis_proto::skills::SkillsFile::read(std::path::Path::new(&skills)).map_err(anyhow::Error::msg)?;
    // Resolved from a spec, as a run's configuration is.
    let spec = praxis_proto::grpc::RunSpec {
        run_id: "bench-sim".into(),
        task: kind.task().to_string(),
        variant: variant.to_string(),
        algo: praxis_proto::config::Algo::Dsr.to_string(),
        actors: 1,
        envs_per_actor: 1,
        epochs: 1,
        steps_per_epoch: 4096,
        seed: 1,
        skills,
        learner_threads: 1,
        ..Default::default()
    };
    let config =
        praxis_coordinator::spec::resolve(&spec, &std::env::temp_dir().join("praxis-bench-sim")).map_err(|e| anyhow::anyhow!("{e}"))?;
    let learner =
        praxis_learner::algo::skill::SkillLearner::new(&config, &burn::tensor::Device::flex().autodiff()).map_err(anyhow::Error::msg)?;
    let sections = learner.sections(0)?;
    let refs: Vec<(&str, &[u8])> = sections.iter().map(|(n, b)| (n.as_str(), b.as_slice())).collect();
    let blob = praxis_proto::weights::encode_blob(&refs);
    let blob = praxis_proto::weights::Blob::parse(&blob).map_err(|e| anyhow::anyhow!("{e}"))?;
    match Policy::from_blob(&blob, kind.obs_dim(), 4, config.ppo.hidden as usize).map_err(anyhow::Error::msg)? {
        (Policy::Hier(actor), normaliser) => Ok((*actor, normaliser, file.meta.horizon)),
        (Policy::Flat(_) | Policy::Hippo(_), _) => anyhow::bail!("a dsr blob should hold a skill-based policy"),
    }
}

/// µs per env step of `steps` random-action steps of `env`, physics only.
fn step_us(env: &mut praxis_actor::tasks::ManipulationEnv, steps: usize) -> anyhow::Result<f64> {
    use praxis_actor::env::Env;
    let mut rng = praxis_policy::rng::Rng::new(7);
    let mut obs = vec![0.0; env.kind.obs_dim()];
    env.reset(&mut obs);
    let started = Instant::now();
    for _ in 0..steps {
        let action: [f32; 4] = std::array::from_fn(|_| rng.range(-1.0, 1.0) as f32);
        let outcome = env.step_physics(&action)?;
        if outcome.terminated || outcome.truncated {
            env.reset(&mut obs);
        }
    }
    Ok(started.elapsed().as_secs_f64() * 1e6 / steps as f64)
}

fn sim(task: Option<praxis_proto::config::Task>, variant: praxis_proto::config::Variant, steps: usize) -> anyhow::Result<()> {
    use praxis_actor::env::Env;
    use praxis_actor::tasks::{ManipulationEnv, TaskKind};
    let kinds: Vec<TaskKind> = match task {
        Some(task) => vec![TaskKind::of(task).with_context(|| format!("--task {task}: not a manipulation task"))?],
        None => TaskKind::ALL.to_vec(),
    };
    let machine = crate::machine::machine();
    println!("praxis bench sim ({}) on one core of {}, {} steps per figure", variant.name(), machine["cpu"].as_str().unwrap_or(""), steps);
    println!("{:<14} {:<14} {:>12} {:>11} {:>9} {:>12}", "task", "mode", "steps/s", "physics µs", "obs µs", "inference µs");
    for kind in kinds {
        // Physics alone (random actions, fastest of 3), and the observation on its own
        // (fastest of 3 runs of the same count): the observation costs well under the noise
        // of a physics measurement, so "physics + obs" is their sum, never a noisy
        // difference of two runs (which once made it faster than physics alone).
        let mut env = ManipulationEnv::new(kind, variant, 1);
        let (mut physics_us, mut obs_us) = (f64::INFINITY, f64::INFINITY);
        let mut obs = vec![0.0; kind.obs_dim()];
        for _ in 0..3 {
            physics_us = physics_us.min(step_us(&mut env, steps / 3)?);
            let started = Instant::now();
            for _ in 0..steps / 3 {
                env.observe(std::hint::black_box(&mut obs));
            }
            obs_us = obs_us.min(started.elapsed().as_secs_f64() * 1e6 / (steps / 3) as f64);
        }
        let report = |mode: String, per_step_us: f64, physics: f64, obs_us: f64, inference: f64| {
            println!("{:<14} {:<14} {:>12.0} {:>11.1} {:>9.2} {:>12.1}", kind.name(), mode, 1e6 / per_step_us, physics, obs_us, inference);
            println!(
                "{}",
                json!({"bench": "sim", "task": kind.name(), "variant": variant.name(), "mode": mode, "steps_per_s": 1e6 / per_step_us,
                       "physics_us": physics, "obs_us": obs_us, "inference_us": inference, "machine": machine})
            );
        };
        report("physics".into(), physics_us, physics_us, 0.0, 0.0);
        report("physics_obs".into(), physics_us + obs_us, physics_us, obs_us, 0.0);
        let (policy, normaliser, horizon) = dsr_actor_policy(kind, variant)?;
        let (od, ad, latent) = (kind.obs_dim(), 4, policy.spec.latent);
        for k in [1usize, 8, 16, 64] {
            let mut envs: Vec<ManipulationEnv> = (0..k).map(|i| ManipulationEnv::new(kind, variant, 100 + i as u64)).collect();
            let mut raw = vec![0.0f32; k * od];
            for (i, env) in envs.iter_mut().enumerate() {
                env.reset(&mut raw[i * od..(i + 1) * od]);
            }
            let mut noise = praxis_policy::rng::Rng::new(11);
            let mut z = vec![0.0f32; k * latent];
            let rounds = (steps / k).max(20);
            let (mut inference, mut stepping) = (Duration::ZERO, Duration::ZERO);
            let started = Instant::now();
            for round in 0..rounds {
                // What an actor does per lockstep step: normalise, a new skill for every env
                // at the start of its segment (here all at once, every H steps), one batched
                // forward of each network, then step every env.
                let t = Instant::now();
                let mut batch = raw.clone();
                normaliser.apply(&mut batch);
                if round % horizon == 0 {
                    z = policy.sample_skills(&batch, &mut noise).0;
                }
                let actions = policy.step(&batch, &z, &mut noise).env_actions;
                inference += t.elapsed();
                let t = Instant::now();
                for (i, env) in envs.iter_mut().enumerate() {
                    let obs = &mut raw[i * od..(i + 1) * od];
                    let outcome = env.step(&actions[i * ad..(i + 1) * ad], obs)?;
                    if outcome.terminated || outcome.truncated {
                        env.reset(obs);
                    }
                }
                stepping += t.elapsed();
            }
            // Per env step, measured in this loop: the envs' steps under the policy's actions
            // (its contacts cost more physics than random actions do), split into physics and
            // the observation measured above, and the inference; the row's steps/s is the
            // loop's whole wall time.
            let total = (rounds * k) as f64;
            let per_step = started.elapsed().as_secs_f64() * 1e6 / total;
            let inference_us = inference.as_secs_f64() * 1e6 / total;
            let env_us = stepping.as_secs_f64() * 1e6 / total;
            report(format!("inference_k{k}"), per_step, (env_us - obs_us).max(0.0), obs_us, inference_us);
        }
    }
    Ok(())
}
