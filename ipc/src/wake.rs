//! How a loop process waits for its next message: blocking on an iceoryx2
//! event, spinning on the subscriber, or spinning for a bounded time and
//! then blocking. The trade-off is CPU against latency; `npd bench`
//! measures it.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use npd_common::config::WakeMechanism;

use crate::rt::mono_ns;

/// Why no message came.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoMessage {
    /// The deadline passed.
    TimedOut,
    /// `stop()` became true.
    Stopped,
}

/// Waits for messages of type `T` by one [`WakeMechanism`].
pub struct Waiter<'a, T: std::fmt::Debug + ZeroCopySend + 'static> {
    subscriber: &'a Subscriber<ipc::Service, T, ()>,
    listener: &'a Listener<ipc::Service>,
    mechanism: WakeMechanism,
}

impl<'a, T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Waiter<'a, T> {
    /// A waiter on `subscriber`, woken through `listener` where the mechanism blocks.
    pub fn new(
        subscriber: &'a Subscriber<ipc::Service, T, ()>,
        listener: &'a Listener<ipc::Service>,
        mechanism: WakeMechanism,
    ) -> Self {
        Waiter {
            subscriber,
            listener,
            mechanism,
        }
    }

    /// Takes the next queued message, if any.
    pub fn try_take(&self) -> Option<T> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Some(*sample.payload()),
            _ => None,
        }
    }

    /// Waits until a message is queued and returns it, or until CLOCK_MONOTONIC
    /// reaches `deadline_ns`, or until `stop()`.
    pub fn wait_until(&self, deadline_ns: u64, stop: &dyn Fn() -> bool) -> Result<T, NoMessage> {
        let spin_until = match self.mechanism {
            WakeMechanism::Event => 0,
            WakeMechanism::Spin => u64::MAX,
            WakeMechanism::SpinThenBlock { spin_us } => mono_ns().saturating_add(spin_us * 1000),
        };
        let mut polls = 0u32;
        loop {
            if let Some(m) = self.try_take() {
                return Ok(m);
            }
            let now = mono_ns();
            if now >= deadline_ns {
                return Err(NoMessage::TimedOut);
            }
            if now < spin_until {
                polls = polls.wrapping_add(1);
                if polls.is_multiple_of(1024) && stop() {
                    return Err(NoMessage::Stopped);
                }
                std::hint::spin_loop();
                continue;
            }
            if stop() {
                return Err(NoMessage::Stopped);
            }
            // Block, but wake at least every 50 ms to look at `stop`.
            let remaining = Duration::from_nanos((deadline_ns - now).min(50_000_000));
            // Errors here (a signal) only end this wait early; the loop re-checks.
            let _ = self.listener.timed_wait(|_| {}, remaining);
        }
    }
}

/// Wakes the peer after a publication, unless it only spins.
pub fn wake_peer(notifier: &Notifier<ipc::Service>, mechanism: WakeMechanism) {
    if mechanism != WakeMechanism::Spin {
        // A failed notify only costs the peer latency (it re-checks on timeout).
        let _ = notifier.notify();
    }
}
