//! How a loop process waits for its next message: blocking on an iceoryx2
//! event, spinning on the subscriber, or spinning for a bounded time and
//! then blocking. The trade-off is CPU against latency; `npd bench`
//! measures it.
//!
//! Blocking never uses iceoryx2's `Listener::timed_wait`: it sets the
//! socket's `SO_RCVTIMEO`, which the kernel counts in scheduler ticks (4 ms
//! at HZ = 250), so a 450 µs wait for a torque that never comes lasted 4-8 ms
//! and a hung controller slowed the plant to one step every ~8 ms.
//! [`block_on`] waits on the listener's file descriptor with `ppoll`, whose
//! timeout is a high-resolution timer, then drains the notifications
//! without blocking.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use npd_model::config::WakeMechanism;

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
            block_on(
                self.listener,
                Duration::from_nanos((deadline_ns - now).min(50_000_000)),
            );
        }
    }
}

/// Blocks until `listener` has a notification or `timeout` has passed (to
/// the microsecond: `ppoll`'s timeout is a high-resolution timer), then
/// takes every pending notification without blocking. A signal ends the
/// wait early; callers re-check their condition and deadline.
pub fn block_on(listener: &Listener<ipc::Service>, timeout: Duration) {
    // SAFETY: the descriptor is the listener's own socket and stays open
    // while `listener` is borrowed; we only poll it.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: one valid pollfd, a valid timeout, no signal mask.
    let ready = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if ready > 0 {
        // Errors only mean nothing was pending after all.
        let _ = listener.try_wait(|_| {});
    }
}

/// Wakes the peer after a publication, unless it only spins.
pub fn wake_peer(notifier: &Notifier<ipc::Service>, mechanism: WakeMechanism) {
    if mechanism != WakeMechanism::Spin {
        // A failed notify only costs the peer latency (it re-checks on timeout).
        let _ = notifier.notify();
    }
}
