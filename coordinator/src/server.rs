//! Serving the coordinator over gRPC, with health and reflection.

use std::future::Future;
use std::sync::Arc;

use praxis_proto::grpc::FILE_DESCRIPTOR_SET;
use praxis_proto::grpc::control_server::ControlServer;
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::service::interceptor::InterceptedService;

use crate::host_slot::HostIdentity;
use crate::hosts::{HostService, MAX_HOST_MESSAGE_BYTES};
use crate::service::Coordinator;
use praxis_proto::grpc::hosts_server::HostsServer;

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("reflection: {0}")]
    Reflection(String),
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("the health listener: {0}")]
    Health(std::io::Error),
}

/// Who may call what: the admin token opens every service; a host credential opens only
/// `praxis.v1.Hosts`, and a host joins only under the name its credential is bound to.
/// With no admin token (the one-user default on loopback) nothing is checked.
#[derive(Clone, Default)]
pub struct Access {
    /// The admin token (`authorization: Bearer <token>`).
    pub token: Option<String>,
    /// Host credentials: (host name, token); the name `*` makes a fleet credential, which
    /// joins under any name not yet joined with another credential.
    pub hosts: Vec<(String, String)>,
    /// TLS for every connection: the server's certificate chain and key (PEM), and a CA
    /// whose certificate a client must present, if any.
    pub tls: Option<Tls>,
    /// A listener that serves `grpc.health.v1.Health` alone, in plaintext, beside a TLS
    /// server: for probes that speak no TLS (Kubernetes' `grpc` probes). It tells only
    /// SERVING or NOT_SERVING.
    pub health: Option<Arc<std::net::TcpListener>>,
}

/// The PEM files of a TLS server.
#[derive(Clone)]
pub struct Tls {
    pub cert: Vec<u8>,
    pub key: Vec<u8>,
    pub client_ca: Option<Vec<u8>>,
}

/// Checks `authorization: Bearer <token>` against the admin token, and on the hosts
/// service also against the host credentials.
#[derive(Clone)]
pub struct BearerAuth {
    expected: Option<Vec<u8>>,
    /// Host credentials as expected headers, with who each is; empty on the services only
    /// the admin may call.
    hosts: Vec<(HostIdentity, Vec<u8>)>,
    /// The names that have a credential of their own: a fleet credential joins under none.
    named: crate::host_slot::NamedHosts,
}

impl BearerAuth {
    pub fn new(token: Option<&str>) -> Self {
        Self { expected: token.map(|t| format!("Bearer {t}").into_bytes()), hosts: Vec::new(), named: Default::default() }
    }

    /// For the hosts service: the admin token, or a host credential.
    fn for_hosts(token: Option<&str>, hosts: &[(String, String)]) -> Self {
        let named = crate::host_slot::NamedHosts(std::sync::Arc::new(
            hosts.iter().filter(|(name, _)| name != "*").map(|(name, _)| name.clone()).collect(),
        ));
        let hosts = hosts
            .iter()
            .enumerate()
            .map(|(i, (name, t))| {
                let who = if name == "*" { HostIdentity::Fleet(i) } else { HostIdentity::Named(name.clone()) };
                (who, format!("Bearer {t}").into_bytes())
            })
            .collect();
        Self { hosts, named, ..Self::new(token) }
    }
}

/// Equal-length comparison that does not stop at the first differing byte.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl tonic::service::Interceptor for BearerAuth {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        let Some(expected) = &self.expected else {
            request.extensions_mut().insert(HostIdentity::Admin);
            return Ok(request);
        };
        let Some(value) = request.metadata().get("authorization") else {
            return Err(tonic::Status::unauthenticated("authorization: missing (send `authorization: Bearer <token>`)"));
        };
        let value = value.as_bytes();
        if constant_time_eq(value, expected) {
            request.extensions_mut().insert(HostIdentity::Admin);
            return Ok(request);
        }
        // Every credential is compared, so the time taken does not tell which matched.
        let host = self.hosts.iter().fold(None, |found, (who, t)| if constant_time_eq(value, t) { Some(who.clone()) } else { found });
        match host {
            Some(who) => {
                request.extensions_mut().insert(who);
                request.extensions_mut().insert(self.named.clone());
                Ok(request)
            }
            None => Err(tonic::Status::unauthenticated("authorization: the bearer token does not match")),
        }
    }
}

/// Calls one connection may have in flight (and HTTP/2 streams open).
pub const MAX_CALLS_PER_CONNECTION: usize = 1024;
/// The longest a call may take to answer.
pub const CALL_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(660);

/// How often the health watchdog probes the coordinator, and how long a probe may take
/// before the coordinator counts as wedged.
pub const HEALTH_PROBE_EVERY: std::time::Duration = std::time::Duration::from_secs(2);
pub const HEALTH_PROBE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Keeps the health status true: every [`HEALTH_PROBE_EVERY`] it runs `probe` (the
/// coordinator's: its run table, locked from the blocking pool its control work uses);
/// one that fails or takes past [`HEALTH_PROBE_TIMEOUT`] turns the server and the control
/// service NOT_SERVING — so a liveness probe sees a wedged coordinator — and the next one
/// that succeeds turns them back.
pub async fn watch_health<F, P>(reporter: tonic_health::server::HealthReporter, probe: P)
where
    P: Fn() -> F,
    F: Future<Output = bool>,
{
    use tonic_health::ServingStatus;
    let mut serving = true;
    loop {
        tokio::time::sleep(HEALTH_PROBE_EVERY).await;
        let ok = matches!(tokio::time::timeout(HEALTH_PROBE_TIMEOUT, probe()).await, Ok(true));
        if ok != serving {
            serving = ok;
            let status = if ok { ServingStatus::Serving } else { ServingStatus::NotServing };
            if !ok {
                tracing::error!(timeout_s = HEALTH_PROBE_TIMEOUT.as_secs(), "the coordinator's control work is stuck: health NOT_SERVING");
            }
            reporter.set_service_status("", status).await;
            reporter.set_service_status(<ControlServer<Coordinator> as tonic::server::NamedService>::NAME, status).await;
        }
    }
}

/// Serves `coordinator` on `listener` until `shutdown` resolves, then stops every run.
/// The caller binds the listener, so a test can serve on 127.0.0.1:0.
pub async fn serve(listener: TcpListener, coordinator: Coordinator, shutdown: impl Future<Output = ()> + Send) -> Result<(), ServeError> {
    serve_with_access(listener, coordinator, Access::default(), shutdown).await
}

/// [`serve`] with every RPC of control and reflection requiring the admin token when one
/// is given, the hosts service taking host credentials too, and TLS when configured.
/// The health service answers without a token: it tells only whether the coordinator
/// serves, and probes that cannot send headers (Kubernetes' `grpc` probes) must reach it.
pub async fn serve_with_access(
    listener: TcpListener,
    coordinator: Coordinator,
    access: Access,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServeError> {
    let (health_reporter, health_service) = tonic_health::server::health_reporter();
    health_reporter.set_serving::<ControlServer<Coordinator>>().await;
    let watchdog = tokio::spawn(watch_health(health_reporter, {
        let coordinator = coordinator.clone();
        move || {
            let coordinator = coordinator.clone();
            async move { tokio::task::spawn_blocking(move || coordinator.runs().all().len()).await.is_ok() }
        }
    }));
    let health_only = match &access.health {
        Some(listener) => {
            let listener = listener.try_clone().and_then(|l| l.set_nonblocking(true).map(|()| l)).map_err(ServeError::Health)?;
            let listener = TcpListener::from_std(listener).map_err(ServeError::Health)?;
            let service = health_service.clone();
            Some(tokio::spawn(
                tonic::transport::Server::builder().add_service(service).serve_with_incoming(TcpListenerStream::new(listener)),
            ))
        }
        None => None,
    };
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
    let auth = BearerAuth::new(access.token.as_deref());
    let host_auth = BearerAuth::for_hosts(access.token.as_deref(), &access.hosts);
    let hosts = HostsServer::new(HostService::new(coordinator.clone()))
        .max_decoding_message_size(MAX_HOST_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_HOST_MESSAGE_BYTES);
    let mut builder = tonic::transport::Server::builder();
    if let Some(tls) = &access.tls {
        let mut config = tonic::transport::ServerTlsConfig::new().identity(tonic::transport::Identity::from_pem(&tls.cert, &tls.key));
        if let Some(ca) = &tls.client_ca {
            config = config.client_ca_root(tonic::transport::Certificate::from_pem(ca));
        }
        builder = builder.tls_config(config)?;
    }
    let result = builder
        // Bounds on what one client can hold open: calls at once on a connection, HTTP/2
        // streams, and how long a call may take to answer (past Evaluate's own 600 s; a
        // stream's messages after its answer are not bounded by it).
        .concurrency_limit_per_connection(MAX_CALLS_PER_CONNECTION)
        .max_concurrent_streams(Some(MAX_CALLS_PER_CONNECTION as u32))
        .timeout(CALL_TIMEOUT)
        // Host streams carry segments: windows for a few epochs' frames in flight, and
        // keepalives so a dead connection is noticed even when nothing is sent.
        .initial_stream_window_size(Some(4 << 20))
        .initial_connection_window_size(Some(16 << 20))
        .http2_keepalive_interval(Some(std::time::Duration::from_secs(1)))
        .http2_keepalive_timeout(Some(crate::hosts::HOST_TIMEOUT))
        .add_service(health_service)
        .add_service(InterceptedService::new(hosts, host_auth))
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
    watchdog.abort();
    if let Some(health_only) = health_only {
        health_only.abort();
    }
    // Runs started while the shutdown was under way.
    coordinator.stop_all().await;
    Ok(result?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::health_server::Health;

    async fn status(service: &impl Health, name: &str) -> i32 {
        let request = tonic::Request::new(tonic_health::pb::HealthCheckRequest { service: name.into() });
        service.check(request).await.unwrap().into_inner().status
    }

    /// A probe that hangs turns the health NOT_SERVING; once it answers again, SERVING.
    #[tokio::test(start_paused = true)]
    async fn a_stuck_probe_turns_the_health_not_serving_and_a_good_one_back() {
        let reporter = tonic_health::server::HealthReporter::new();
        let service = tonic_health::server::HealthService::from_health_reporter(reporter.clone());
        reporter.set_serving::<ControlServer<Coordinator>>().await;
        let control = <ControlServer<Coordinator> as tonic::server::NamedService>::NAME;
        let stuck = Arc::new(AtomicBool::new(true));
        let flag = stuck.clone();
        tokio::spawn(watch_health(reporter, move || {
            let stuck = flag.load(Ordering::SeqCst);
            async move {
                if stuck {
                    std::future::pending::<()>().await;
                }
                true
            }
        }));
        tokio::time::sleep(HEALTH_PROBE_EVERY + HEALTH_PROBE_TIMEOUT + std::time::Duration::from_secs(1)).await;
        assert_eq!(status(&service, "").await, ServingStatus::NotServing as i32);
        assert_eq!(status(&service, control).await, ServingStatus::NotServing as i32);
        stuck.store(false, Ordering::SeqCst);
        tokio::time::sleep(HEALTH_PROBE_EVERY * 2).await;
        assert_eq!(status(&service, "").await, ServingStatus::Serving as i32);
        assert_eq!(status(&service, control).await, ServingStatus::Serving as i32);
    }
}
