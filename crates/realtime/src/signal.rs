//! The SIGINT/SIGTERM latch of a process.

/// SIGINT/SIGTERM latch of a process: set once a signal arrives.
#[derive(Debug, Clone)]
pub struct StopSignal {
    int: std::sync::Arc<std::sync::atomic::AtomicBool>,
    term: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl StopSignal {
    /// Installs the handlers (they only set a flag).
    pub fn install() -> std::io::Result<StopSignal> {
        let s = StopSignal {
            int: Default::default(),
            term: Default::default(),
        };
        signal_hook::flag::register(signal_hook::consts::SIGINT, s.int.clone())?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, s.term.clone())?;
        Ok(s)
    }

    /// True once SIGINT or SIGTERM arrived.
    pub fn raised(&self) -> bool {
        self.signal().is_some()
    }

    /// The signal number that arrived, if any.
    pub fn signal(&self) -> Option<i32> {
        use std::sync::atomic::Ordering::Relaxed;
        if self.int.load(Relaxed) {
            Some(signal_hook::consts::SIGINT)
        } else if self.term.load(Relaxed) {
            Some(signal_hook::consts::SIGTERM)
        } else {
            None
        }
    }
}
