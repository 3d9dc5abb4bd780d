//! The live NatNet client (tokio): command and data sockets, version negotiation, keepalive,
//! clock offset and latency, frame-gap accounting and reconnection.

/// Client failures that end the stream (transient trouble is retried, not reported here).
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("NatNet client: {what}: {source}")]
    Socket {
        what: String,
        source: std::io::Error,
    },
}
