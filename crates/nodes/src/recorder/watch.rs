//! When the recorder flushes and when it stops: [`Watch`] keeps when it
//! last heard from the loop, last flushed and saw a stop signal, and says
//! why a recording ended ([`End`]). No I/O but the look at the plant's node.

use npd_model::Config;
use npd_protocol::names;
use npd_protocol::services::{self, RunId};
use npd_realtime::StopSignal;

/// The log is flushed (a chunk ended) at least this often, so that a crash
/// loses at most this much.
const FLUSH_EVERY_NS: u64 = 1_000_000_000;

/// After a stop signal, how long the recorder goes on taking what is left.
const SIGNAL_GRACE_NS: u64 = 2_000_000_000;

/// Why the recording ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum End {
    /// The plant's stop event came, and everything before it was written.
    Complete,
    /// Nothing came for a liveness timeout and the plant's node is gone.
    PlantSilent,
    /// A stop signal, and its grace period is over.
    Signal,
    /// Nothing at all came within the startup timeout: an error.
    NoPlant,
}

impl End {
    /// Its name in [`RecorderSummary::ended_by`].
    pub(super) fn name(self) -> &'static str {
        match self {
            End::Complete => "complete",
            End::PlantSilent => "plant_silent",
            End::Signal => "signal",
            End::NoPlant => "no_plant",
        }
    }
}

/// When the recorder last heard from the loop, last flushed, and saw the
/// stop signal: what decides when to flush and when to stop.
pub(super) struct Watch {
    start_mono: u64,
    /// When the last message of any topic came.
    pub(super) last_message: Option<u64>,
    last_flush: u64,
    signal_at: Option<u64>,
}

impl Watch {
    pub(super) fn new(now: u64) -> Watch {
        Watch {
            start_mono: now,
            last_message: None,
            last_flush: now,
            signal_at: None,
        }
    }

    /// Whether the log is due a flush at `now` (then it counts as flushed).
    pub(super) fn flush_due(&mut self, now: u64) -> bool {
        let due = now - self.last_flush >= FLUSH_EVERY_NS;
        if due {
            self.last_flush = now;
        }
        due
    }

    /// Whether to stop at `now` for want of messages or because of a signal.
    pub(super) fn end(
        &mut self,
        now: u64,
        cfg: &Config,
        run: &RunId,
        stop_signal: &StopSignal,
    ) -> Option<End> {
        if stop_signal.raised() {
            let at = *self.signal_at.get_or_insert(now);
            if now - at > SIGNAL_GRACE_NS {
                return Some(End::Signal);
            }
        }
        let liveness = cfg.runtime.liveness_timeout_ms * 1_000_000;
        match self.last_message {
            // Silent but alive is slow or stopped, not gone: look again
            // after another liveness timeout.
            Some(t) if now - t > liveness && services::node_alive(run, names::node::PLANT) => {
                self.last_message = Some(now);
                None
            }
            Some(t) if now - t > liveness => {
                eprintln!(
                    "recorder: nothing from the plant for {} ms and its node is gone; finishing the log",
                    cfg.runtime.liveness_timeout_ms
                );
                Some(End::PlantSilent)
            }
            None if now - self.start_mono > cfg.runtime.startup_timeout_ms * 1_000_000 => {
                Some(if stop_signal.raised() {
                    End::Signal
                } else {
                    End::NoPlant
                })
            }
            _ => None,
        }
    }
}
