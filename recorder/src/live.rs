//! The live view of a run: the log's topics served over the Foxglove
//! WebSocket protocol (the `foxglove` crate's server), so that "Open
//! connection" in Foxglove or Lichtblick shows the arm and the plots while
//! the loop runs.
//!
//! It runs in the recorder process, never in the plant or the controller:
//! the recorder hands it each message exactly as it writes it into the log
//! (same topics, schemas, JSON bytes and log time), and the server's own
//! threads send it on; a slow or absent viewer costs the recorder a queue
//! push and nothing else.

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

use crate::log::SCHEMAS;

/// Environment variable through which `npd run --live ADDR` tells the
/// recorder process where to listen.
pub const LIVE_ENV: &str = "NPD_LIVE";

/// Default address of `npd run --live`.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// The server could not start.
#[derive(Debug, thiserror::Error)]
#[error("live view: cannot serve on {addr}: {message}")]
pub struct LiveError {
    /// Where it was to listen.
    pub addr: String,
    /// Why not.
    pub message: String,
}

/// A running live view; stops when dropped (with the process).
pub struct LiveServer {
    channels: Vec<Arc<RawChannel>>,
    port: u16,
    _server: foxglove::WebSocketServerHandle,
    // The channels reach the server through the context: keep it.
    _context: Arc<Context>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("port", &self.port)
            .finish()
    }
}

impl LiveServer {
    /// Listens on `addr` (`HOST:PORT`; port 0 picks a free one) and
    /// advertises every topic of the log.
    pub fn start(addr: &str) -> Result<LiveServer, LiveError> {
        let err = |message: String| LiveError {
            addr: addr.to_owned(),
            message,
        };
        let sock: SocketAddr = addr
            .parse()
            .map_err(|e| err(format!("not HOST:PORT ({e})")))?;
        let ctx = Context::new();
        let server = WebSocketServer::new()
            .name("npd-rt")
            .bind(sock.ip().to_string(), sock.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|e| err(e.to_string()))?;
        let channels = SCHEMAS
            .iter()
            .map(|(topic, name, schema)| {
                ChannelBuilder::new(*topic)
                    .message_encoding("json")
                    .schema(Schema::new(*name, "jsonschema", schema.as_bytes()))
                    .context(&ctx)
                    .build_raw()
                    .map_err(|e| err(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(LiveServer {
            channels,
            port: server.port(),
            _server: server,
            _context: ctx,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Sends a message of the topic at `channel` (an index into
    /// [`SCHEMAS`]) to the subscribed viewers.
    pub fn log(&self, channel: usize, log_time_ns: u64, json: &[u8]) {
        if let Some(c) = self.channels.get(channel) {
            c.log_with_meta(json, PartialMetadata::with_log_time(log_time_ns));
        }
    }
}
