//! Serving the coordinator over gRPC, with health and reflection.

use std::future::Future;

use praxis_proto::grpc::FILE_DESCRIPTOR_SET;
use praxis_proto::grpc::control_server::ControlServer;
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;

use crate::service::Coordinator;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("reflection: {0}")]
    Reflection(String),
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
}

/// Serves `coordinator` on `listener` until `shutdown` resolves, then stops every run.
/// The caller binds the listener, so a test can serve on 127.0.0.1:0.
pub async fn serve(listener: TcpListener, coordinator: Coordinator, shutdown: impl Future<Output = ()> + Send) -> Result<(), ServeError> {
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<ControlServer<Coordinator>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(|e| ServeError::Reflection(e.to_string()))?;
    let result = tonic::transport::Server::builder()
        .add_service(health_service)
        .add_service(reflection)
        .add_service(ControlServer::new(coordinator.clone()))
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
        .await;
    coordinator.stop_all().await;
    Ok(result?)
}
