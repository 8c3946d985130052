//! Serving the coordinator over gRPC, with health and reflection.

use std::future::Future;

use praxis_proto::grpc::FILE_DESCRIPTOR_SET;
use praxis_proto::grpc::control_server::ControlServer;
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::service::interceptor::InterceptedService;

use crate::hosts::{HostService, MAX_HOST_MESSAGE_BYTES};
use crate::service::Coordinator;
use praxis_proto::grpc::hosts_server::HostsServer;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("reflection: {0}")]
    Reflection(String),
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
}

/// Checks `authorization: Bearer <token>` on every request when a token is set.
#[derive(Clone)]
pub struct BearerAuth {
    expected: Option<Vec<u8>>,
}

impl BearerAuth {
    pub fn new(token: Option<&str>) -> Self {
        Self { expected: token.map(|t| format!("Bearer {t}").into_bytes()) }
    }
}

/// Equal-length comparison that does not stop at the first differing byte.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl tonic::service::Interceptor for BearerAuth {
    fn call(&mut self, request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        let Some(expected) = &self.expected else { return Ok(request) };
        match request.metadata().get("authorization") {
            Some(value) if constant_time_eq(value.as_bytes(), expected) => Ok(request),
            Some(_) => Err(tonic::Status::unauthenticated("authorization: the bearer token does not match")),
            None => Err(tonic::Status::unauthenticated("authorization: missing (send `authorization: Bearer <token>`)")),
        }
    }
}

/// Serves `coordinator` on `listener` until `shutdown` resolves, then stops every run.
/// The caller binds the listener, so a test can serve on 127.0.0.1:0.
pub async fn serve(listener: TcpListener, coordinator: Coordinator, shutdown: impl Future<Output = ()> + Send) -> Result<(), ServeError> {
    serve_with_auth(listener, coordinator, None, shutdown).await
}

/// [`serve`] with every RPC of control and reflection requiring `token` when one is given.
/// The health service answers without it: it tells only whether the coordinator serves,
/// and probes that cannot send headers (Kubernetes' `grpc` probes) must reach it.
pub async fn serve_with_auth(
    listener: TcpListener,
    coordinator: Coordinator,
    token: Option<&str>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<ControlServer<Coordinator>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServeError::Reflection(e.to_string()))?;
    // v1alpha too: Python's grpcio-reflection, older grpcurl builds and GUI clients speak
    // only that one.
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .map_err(|e| ServeError::Reflection(e.to_string()))?;
    // On shutdown every run is stopped *before* tonic's graceful shutdown waits for open
    // calls: a WatchRun stream ends only when its run does, so stopping the runs afterwards
    // would wait forever on any connected watcher.
    let stopping = coordinator.clone();
    // Connections we accept ourselves get no TCP_NODELAY from tonic: without it, a small
    // message after a large one (a host's last frames, a marker) waits on the peer's
    // delayed ACK, ~40 ms (measured with `praxis bench hosts`).
    let incoming = tokio_stream::StreamExt::map(TcpListenerStream::new(listener), |stream| {
        if let Ok(stream) = &stream {
            let _ = stream.set_nodelay(true);
        }
        stream
    });
    let auth = BearerAuth::new(token);
    let hosts = HostsServer::new(HostService::new(coordinator.clone()))
        .max_decoding_message_size(MAX_HOST_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_HOST_MESSAGE_BYTES);
    let result = tonic::transport::Server::builder()
        // Host streams carry segments: windows for a few epochs' frames in flight, and
        // keepalives so a dead connection is noticed even when nothing is sent.
        .initial_stream_window_size(Some(4 << 20))
        .initial_connection_window_size(Some(16 << 20))
        .http2_keepalive_interval(Some(std::time::Duration::from_secs(1)))
        .http2_keepalive_timeout(Some(crate::hosts::HOST_TIMEOUT))
        .add_service(health_service)
        .add_service(InterceptedService::new(hosts, auth.clone()))
        .add_service(InterceptedService::new(reflection, auth.clone()))
        .add_service(InterceptedService::new(reflection_v1alpha, auth.clone()))
        .add_service(InterceptedService::new(
            ControlServer::new(coordinator.clone()).max_decoding_message_size(coordinator.limits().max_message_bytes),
            auth.clone(),
        ))
        .serve_with_incoming_shutdown(incoming, async move {
            shutdown.await;
            stopping.stop_all().await;
        })
        .await;
    // Runs started while the shutdown was under way.
    coordinator.stop_all().await;
    Ok(result?)
}
