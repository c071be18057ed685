//! The live line of `npd run` on a terminal: steps done of planned, elapsed
//! time, misses so far, and the last second's wake-up and round-trip p99.
//!
//! It reads the log as the recorder completes its chunks ([`LogTail`]), so
//! it adds nothing to the loop's processes or their IPC; it is as fresh as
//! the last flushed chunk (at most a second old).

use std::collections::VecDeque;
use std::io::IsTerminal;
use std::path::Path;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use npd_log::records::TimingRecord;
use npd_log::tail::LogTail;

/// How often the log is read.
const POLL: Duration = Duration::from_millis(250);

/// The live line, or nothing (not a terminal, `--json`).
pub struct LiveProgress {
    bar: Option<ProgressBar>,
    tail: LogTail,
    last_poll: Instant,
    misses: u64,
    steps_per_second: u64,
    window: VecDeque<(u64, i64, u64)>,
}

/// Whether `npd run` shows the live line: stdout and stderr are terminals
/// and the summary is not JSON.
pub fn wanted(json: bool) -> bool {
    !json && std::io::stdout().is_terminal() && std::io::stderr().is_terminal()
}

/// The p99 of `v` (nearest rank), or None when empty.
pub fn p99<T: Copy + Ord>(v: &mut [T]) -> Option<T> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let rank = (v.len() * 99).div_ceil(100);
    Some(v[rank.max(1) - 1])
}

impl LiveProgress {
    /// Follows `log` of a run of `planned` steps at `rate_hz`; draws on
    /// stderr only when `show`.
    pub fn new(show: bool, log: &Path, planned: u64, rate_hz: f64) -> LiveProgress {
        let bar = show.then(|| {
            let bar = ProgressBar::with_draw_target(Some(planned), ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{bar:20} {pos}/{len} steps {elapsed_precise} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_message("(from the log, once a chunk is written)");
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        });
        LiveProgress {
            bar,
            tail: LogTail::new(log),
            last_poll: Instant::now(),
            misses: 0,
            steps_per_second: (rate_hz.round() as u64).max(1),
            window: VecDeque::new(),
        }
    }

    /// Reads the log when due and redraws; cheap to call every few ms.
    pub fn tick(&mut self) {
        if self.bar.is_none() || self.last_poll.elapsed() < POLL {
            return;
        }
        self.last_poll = Instant::now();
        let Ok(update) = self.tail.poll() else { return };
        if update.timings.is_empty() {
            return;
        }
        let line = self.add(&update.timings);
        if let Some(bar) = &self.bar {
            if let Some(seq) = update.last_state_seq {
                bar.set_position(seq + 1);
            }
            bar.set_message(line);
        }
    }

    /// Takes in new step timings; returns the text of the live line.
    fn add(&mut self, timings: &[TimingRecord]) -> String {
        for t in timings {
            self.misses += u64::from(t.deadline_miss);
            self.window
                .push_back((t.seq, t.wake_late_ns, t.round_trip_ns));
        }
        let last = self.window.back().map_or(0, |w| w.0);
        while self
            .window
            .front()
            .is_some_and(|w| w.0 + self.steps_per_second <= last)
        {
            self.window.pop_front();
        }
        let mut wake: Vec<i64> = self.window.iter().map(|w| w.1).collect();
        let mut rt: Vec<u64> = self.window.iter().map(|w| w.2).collect();
        let us = |ns: f64| ns / 1e3;
        format!(
            "| misses {} | last s p99: wake {:.0} µs, rt {:.0} µs",
            self.misses,
            us(p99(&mut wake).unwrap_or(0) as f64),
            us(p99(&mut rt).unwrap_or(0) as f64)
        )
    }

    /// Removes the line (the summary follows).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p99_is_the_nearest_rank() {
        // 1..=1000: the 990th value; 1..=10: the 10th; one value: itself.
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        assert_eq!(p99(&mut v), Some(990));
        let mut v: Vec<u64> = (1..=10).collect();
        assert_eq!(p99(&mut v), Some(10));
        assert_eq!(p99(&mut [7u64]), Some(7));
        assert_eq!(p99::<u64>(&mut []), None);
    }

    #[test]
    fn the_line_counts_misses_and_keeps_the_last_second() {
        let mut p = LiveProgress::new(false, Path::new("/nonexistent"), 3000, 1000.0);
        let t = |seq: u64, wake: i64, rt: u64, miss: bool| TimingRecord {
            seq,
            t: seq as f64 / 1000.0,
            wake_late_ns: wake,
            round_trip_ns: rt,
            compute_ns: 0,
            physics_ns: 0,
            state_latency_ns: 0,
            deadline_miss: miss,
            torque_rejected: false,
            safe_action: false,
        };
        // A first second with huge latencies and 3 misses…
        let first: Vec<_> = (0..1000)
            .map(|k| t(k, 9_000_000, 9_000_000, k % 400 == 0))
            .collect();
        let line = p.add(&first);
        assert!(
            line.contains("misses 3 ") && line.contains("wake 9000 µs"),
            "{line}"
        );
        // …then a quiet second: the p99 is of the last second only.
        let second: Vec<_> = (1000..2000)
            .map(|k| t(k, 50_000, (k - 1000) * 100, false))
            .collect();
        let line = p.add(&second);
        assert!(line.contains("misses 3 "), "{line}");
        assert!(line.contains("wake 50 µs, rt 99 µs"), "{line}");
    }
}
