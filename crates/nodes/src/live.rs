//! The live view of a run: the log's topics served over the Foxglove
//! WebSocket protocol (the `foxglove` crate's server), so that "Open
//! connection" in Foxglove or Lichtblick shows the arm and the plots while
//! the loop runs.
//!
//! It runs in the recorder process, never in the plant or the controller:
//! the recorder hands it each message exactly as it writes it into the log
//! (same topics, schemas, CDR bytes and log time), and the server's own
//! threads send it on; a slow or absent viewer costs the recorder a queue
//! push and nothing else.
//!
//! A viewer draws at screen rate, not at 1 kHz: the live view sends at most
//! one message per topic in each 1/`rate_hz` of log time (the first of
//! each such interval), except `/npd/events`, `/rosout` and
//! `/robot_description`, of which it sends
//! every record; `/robot_description` (latched: written once) is sent
//! again every second, for a viewer that connects later. A viewer on a small machine falls behind a 1 kHz feed of
//! seven topics, and once starved the recorder (docs/foxglove.md, "Rate").
//! The log itself always holds every message.

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

use npd_log::format::{EVERY_RECORD_LIVE, TOPICS};
use npd_log::ros2;
use npd_log::write::MessageSink;
use npd_protocol::names::env;

/// Environment variable through which `npd run --live ADDR` tells the
/// recorder process where to listen.
pub const LIVE_ENV: &str = env::LIVE;

/// Environment variable through which `npd run --live-rate HZ` tells the
/// recorder process how often to send each topic (absent: [`DEFAULT_RATE_HZ`]).
pub const LIVE_RATE_ENV: &str = env::LIVE_RATE;

/// Environment variable set (to `1`) when the recorder should not say where
/// it serves the live view (`npd bench`, whose rounds start many loops).
pub const LIVE_QUIET_ENV: &str = env::LIVE_QUIET;

/// Default address of `npd run --live`.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Default of `npd run --live-rate`: messages per second and topic.
pub const DEFAULT_RATE_HZ: f64 = 100.0;

/// How long a live view stays after its last message before it closes:
/// the server's client tasks send what is queued, and on stopping send
/// the close frame without draining the queue (foxglove 0.30's poller), so
/// the run's last records (its `stop` on `/rosout`) were lost now and then.
pub const LINGER: std::time::Duration = std::time::Duration::from_millis(300);

/// Which message of a topic the live view sends: at most one in each
/// `period_ns` of log time, the first of it (a pure rule, tested alone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decimator {
    period_ns: u64,
    last_slot: Option<u64>,
}

impl Decimator {
    /// At most `rate_hz` messages per second of log time; `rate_hz` must be
    /// finite and positive (a rate of at least the loop's passes every step).
    pub fn new(rate_hz: f64) -> Decimator {
        assert!(rate_hz.is_finite() && rate_hz > 0.0, "rate {rate_hz}");
        Decimator {
            period_ns: ((1e9 / rate_hz).round() as u64).max(1),
            last_slot: None,
        }
    }

    /// Whether the message at `log_time_ns` is sent: it is the first one in
    /// its slot `log_time_ns / period`. Log times that go back (they do not
    /// in a log) are sent.
    pub fn pass(&mut self, log_time_ns: u64) -> bool {
        let slot = log_time_ns / self.period_ns;
        if self.last_slot.is_some_and(|last| slot == last) {
            return false;
        }
        self.last_slot = Some(slot);
        true
    }
}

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
    /// Per channel; `None` for the topics of which every record is sent.
    decimators: Vec<Option<Decimator>>,
    /// The last message of each latched topic, sent again every second.
    latched: Vec<(usize, Vec<u8>)>,
    /// Log time of the last sending of the latched messages, ns.
    latched_sent_ns: u64,
    port: u16,
    _server: foxglove::WebSocketServerHandle,
    // The channels reach the server through the context: keep it.
    _context: Arc<Context>,
}

impl Drop for LiveServer {
    /// Stays [`LINGER`] for the queued messages, then stops the server.
    fn drop(&mut self) {
        std::thread::sleep(LINGER);
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("port", &self.port)
            .finish()
    }
}

impl LiveServer {
    /// Listens on `addr` (`HOST:PORT`; port 0 picks a free one), advertises
    /// every topic of the log and sends each at most `rate_hz` times a
    /// second of log time ([`Decimator`]; `/npd/events`, `/rosout` and `/robot_description` in full).
    pub fn start(addr: &str, rate_hz: f64) -> Result<LiveServer, LiveError> {
        let err = |message: String| LiveError {
            addr: addr.to_owned(),
            message,
        };
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(err(format!(
                "live rate {rate_hz} Hz is not a positive number"
            )));
        }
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
        let channels = TOPICS
            .iter()
            .map(|def| {
                let schema = (def.schema)();
                ChannelBuilder::new(def.topic)
                    .message_encoding(ros2::MESSAGE_ENCODING)
                    .schema(Schema::new(
                        def.schema_name,
                        ros2::SCHEMA_ENCODING,
                        schema.into_bytes(),
                    ))
                    .context(&ctx)
                    .build_raw()
                    .map_err(|e| err(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let decimators = (0..TOPICS.len())
            .map(|c| (!EVERY_RECORD_LIVE.contains(&c)).then(|| Decimator::new(rate_hz)))
            .collect();
        Ok(LiveServer {
            channels,
            decimators,
            latched: Vec::new(),
            latched_sent_ns: 0,
            port: server.port(),
            _server: server,
            _context: ctx,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }
}

impl MessageSink for LiveServer {
    /// Sends a message of the topic at `channel` (an index into
    /// [`TOPICS`]) to the subscribed viewers, if its [`Decimator`] passes it.
    fn log(&mut self, channel: usize, log_time_ns: u64, bytes: &[u8]) {
        if TOPICS.get(channel).is_some_and(|d| d.latched) {
            self.latched.retain(|(c, _)| *c != channel);
            self.latched.push((channel, bytes.to_vec()));
            self.latched_sent_ns = log_time_ns;
        } else if log_time_ns.saturating_sub(self.latched_sent_ns) >= 1_000_000_000 {
            self.latched_sent_ns = log_time_ns;
            for (c, b) in &self.latched {
                self.channels[*c].log_with_meta(b, PartialMetadata::with_log_time(log_time_ns));
            }
        }
        if let Some(Some(d)) = self.decimators.get_mut(channel)
            && !d.pass(log_time_ns)
        {
            return;
        }
        if let Some(c) = self.channels.get(channel) {
            c.log_with_meta(bytes, PartialMetadata::with_log_time(log_time_ns));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sent log times of `times` through a fresh decimator.
    fn sent(rate_hz: f64, times: &[u64]) -> Vec<u64> {
        let mut d = Decimator::new(rate_hz);
        times.iter().copied().filter(|&t| d.pass(t)).collect()
    }

    #[test]
    fn one_message_per_interval_of_log_time_the_first_of_it() {
        // 1 kHz steps with jitter, 1 s from an odd start: at 100 Hz, the
        // first step of every 10 ms slot, counted here by hand.
        let start = 1_765_000_000_123_456_789u64;
        let times: Vec<u64> = (0..1000u64)
            .map(|k| start + k * 1_000_000 + (k * 7919 % 300_000))
            .collect();
        let got = sent(100.0, &times);
        let mut want = Vec::new();
        let mut slots = std::collections::BTreeSet::new();
        for &t in &times {
            if slots.insert(t / 10_000_000) {
                want.push(t);
            }
        }
        assert_eq!(got, want);
        assert!((100..=101).contains(&got.len()), "{}", got.len());
        // No two sent messages in the same 10 ms slot, none skipped.
        assert!(
            got.windows(2)
                .all(|w| w[1] / 10_000_000 > w[0] / 10_000_000)
        );
    }

    #[test]
    fn a_rate_at_least_the_loops_sends_every_step() {
        let times: Vec<u64> = (0..500u64).map(|k| 5 + k * 1_000_000).collect();
        assert_eq!(sent(1000.0, &times), times);
        assert_eq!(sent(5000.0, &times), times);
        // Below it, fewer: 250 Hz keeps every fourth 1 ms step.
        assert_eq!(sent(250.0, &times).len(), 125);
    }

    #[test]
    fn a_rate_that_is_not_positive_is_refused_with_the_address() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = LiveServer::start("127.0.0.1:0", bad).unwrap_err();
            assert!(e.to_string().contains("127.0.0.1:0"), "{e}");
            assert!(e.to_string().contains("live rate"), "{e}");
        }
    }
}
