//! `praxis bench transport`: one segment-sized message between two processes over
//! iceoryx2, between two threads over a std channel, and over tonic on loopback —
//! latency percentiles and bulk throughput.

use iceoryx2::prelude::*;
use praxis_proto::frame::SegmentLayout;
use praxis_proto::grpc::transport_bench_client::TransportBenchClient;
use praxis_proto::grpc::transport_bench_server::{TransportBench, TransportBenchServer};
use praxis_proto::grpc::{BenchChunk, BenchSummary};

use super::*;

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
    let node = praxis_proto::services::create_node(&format!("bench-{instance}"), "", None).map_err(anyhow::Error::msg)?;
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
pub(super) fn transport_peer(instance: &str) -> anyhow::Result<()> {
    let node = praxis_proto::services::create_node(&format!("bench-{instance}"), "", None).map_err(anyhow::Error::msg)?;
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

pub(super) fn transport(latency_samples: usize, throughput_mb: usize) -> anyhow::Result<()> {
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
