//! Clocks, absolute-deadline sleep and the real-time setup of a loop thread.
//!
//! `sleep_until` uses `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, so a
//! late wake-up never shifts later deadlines (iceoryx2's `Node::wait` is a
//! relative sleep and its WaitSet interval is millisecond-grained).

/// CLOCK_MONOTONIC in ns.
pub fn mono_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CLOCK_REALTIME in ns since the UNIX epoch.
pub fn wall_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec; both clocks exist on every Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute). Returns
/// early only when a signal interrupts the sleep and `interrupted()` says so.
pub fn sleep_until(deadline_ns: u64, interrupted: impl Fn() -> bool) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR || interrupted() {
            return;
        }
    }
}

/// What to ask of the OS for a time-critical thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeRequest {
    /// SCHED_FIFO priority 1-99; `None` keeps SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    /// Pin the thread to this CPU.
    pub cpu: Option<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Ask the kernel to keep every CPU out of deep idle states while the
    /// process lives (PM QoS, `/dev/cpu_dma_latency` = 0), as cyclictest does.
    pub cpu_latency_zero: bool,
}

/// What the OS granted; refusals are reported, never fatal.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeGrant {
    /// SCHED_FIFO in force.
    pub fifo: bool,
    /// Pinned to the requested CPU.
    pub pinned: bool,
    /// Memory locked.
    pub memory_locked: bool,
    /// Timer slack set to 1 ns (SCHED_OTHER threads have 50 µs by default).
    pub timer_slack_1ns: bool,
    /// `/dev/cpu_dma_latency` held at 0 µs.
    pub cpu_latency_zero: bool,
    /// One line per refusal, for the process to print once.
    pub refusals: Vec<String>,
}

/// Applies `req` to the calling thread.
pub fn setup_realtime(req: &RealtimeRequest) -> RealtimeGrant {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes an unsigned long; always permitted.
    let slack = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) } == 0;
    let mut g = RealtimeGrant {
        timer_slack_1ns: slack,
        ..RealtimeGrant::default()
    };
    if req.lock_memory {
        // SAFETY: plain syscall.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            g.memory_locked = true;
        } else {
            g.refusals.push(format!(
                "mlockall refused ({}); memory may be paged",
                std::io::Error::last_os_error()
            ));
        }
    }
    if req.cpu_latency_zero {
        match hold_cpu_latency_zero() {
            Ok(()) => g.cpu_latency_zero = true,
            Err(e) => g.refusals.push(format!(
                "/dev/cpu_dma_latency refused ({e}); CPUs may enter deep idle states"
            )),
        }
    }
    if let Some(cpu) = req.cpu {
        match pin_to_cpu(cpu) {
            Ok(()) => g.pinned = true,
            Err(e) => g
                .refusals
                .push(format!("pinning to CPU {cpu} refused ({e})")),
        }
    }
    if let Some(p) = req.fifo_priority {
        use thread_priority::*;
        let r = ThreadPriorityValue::try_from(p)
            .map_err(|e| e.to_string())
            .and_then(|v| {
                set_thread_priority_and_policy(
                    thread_native_id(),
                    ThreadPriority::Crossplatform(v),
                    ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
                )
                .map_err(|e| format!("{e:?}"))
            });
        match r {
            Ok(()) => g.fifo = true,
            Err(e) => g.refusals.push(format!(
                "SCHED_FIFO priority {p} refused ({e}); running with normal priority"
            )),
        }
    }
    g
}

/// Writes 0 to `/dev/cpu_dma_latency` and keeps the file open until the
/// process exits: the kernel then keeps CPUs out of idle states whose exit
/// latency exceeds 0 µs. Waking a CPU from a deep idle state costs tens of µs
/// on a VM like this one; cyclictest does the same by default.
pub fn hold_cpu_latency_zero() -> std::io::Result<()> {
    use std::io::Write;
    static HELD: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();
    if HELD.get().is_some() {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    f.write_all(&0i32.to_ne_bytes())?;
    let _ = HELD.set(f);
    Ok(())
}

/// Pins the calling thread to one CPU.
pub fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
    }
    // SAFETY: cpu_set_t is plain data; CPU_SET bounds-checks against CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// The CPU and SCHED_FIFO priority asked for another program's process (an
/// external controller): applied in the child between fork and exec, so the
/// program and every thread and process it starts inherit them, then checked
/// from the parent, which alone can report what was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChildRealtime {
    /// Pin the process to this CPU.
    pub cpu: Option<usize>,
    /// SCHED_FIFO at this priority (1-99); `None` keeps SCHED_OTHER.
    pub fifo_priority: Option<u8>,
}

impl ChildRealtime {
    /// Applies the request to the calling process, ignoring refusals. Only
    /// async-signal-safe system calls: fit for `CommandExt::pre_exec`.
    pub fn apply_to_self(&self) {
        if let Some(cpu) = self.cpu
            && cpu < libc::CPU_SETSIZE as usize
        {
            // SAFETY: cpu_set_t is plain data, cpu is below CPU_SETSIZE.
            unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            }
        }
        if let Some(p) = self.fifo_priority {
            let param = libc::sched_param {
                sched_priority: i32::from(p),
            };
            // SAFETY: plain system call on the calling process.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        }
    }

    /// What the process `pid` was granted of the request, with one line
    /// per refusal (none when nothing was asked).
    pub fn granted(&self, pid: u32) -> RealtimeGrant {
        let mut g = RealtimeGrant::default();
        let pid = pid as libc::pid_t;
        if let Some(cpu) = self.cpu {
            let cpus = affinity_of(pid);
            g.pinned = cpus == [cpu];
            if !g.pinned {
                g.refusals.push(format!(
                    "pinning to CPU {cpu} refused (it may run on CPUs {cpus:?})"
                ));
            }
        }
        if let Some(p) = self.fifo_priority {
            let mut param = libc::sched_param { sched_priority: 0 };
            // SAFETY: plain system calls; param is written by the kernel.
            let (policy, read) = unsafe {
                (
                    libc::sched_getscheduler(pid),
                    libc::sched_getparam(pid, &mut param),
                )
            };
            g.fifo =
                policy == libc::SCHED_FIFO && read == 0 && param.sched_priority == i32::from(p);
            if !g.fifo {
                g.refusals.push(format!(
                    "SCHED_FIFO priority {p} refused (it needs CAP_SYS_NICE or an RLIMIT_RTPRIO of {p}); it runs with normal priority"
                ));
            }
        }
        g
    }
}

/// The CPUs the process `pid` may run on (empty if it cannot be read).
pub fn affinity_of(pid: libc::pid_t) -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data written by the kernel; CPU_ISSET is
    // bounds-checked against CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Peak resident set size of this process, bytes: VmHWM, and at least
/// `seen` (an earlier [`rss_bytes`]). Linux counts RSS per CPU and reads the
/// sum approximately (up to a batch of pages per CPU), so a VmHWM read at
/// the end can come out below a VmRSS read at the start (seen: 64 pages on
/// 2 CPUs); the peak is never below what was seen.
pub fn peak_rss_bytes(seen: Option<u64>) -> Option<u64> {
    let hwm = status_kb("VmHWM:");
    match (hwm, seen) {
        (Some(h), Some(s)) => Some(h.max(s)),
        (h, s) => h.or(s),
    }
}

/// CPU time (user + system) this process has used, s.
pub fn cpu_seconds() -> f64 {
    rusage_seconds(libc::RUSAGE_SELF)
}

/// CPU time (user + system) the calling thread has used, s.
pub fn thread_cpu_seconds() -> f64 {
    rusage_seconds(libc::RUSAGE_THREAD)
}

fn rusage_seconds(who: libc::c_int) -> f64 {
    // SAFETY: ru is plain data written by the kernel.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(who, &mut ru) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Current resident set size of this process (VmRSS), bytes.
pub fn rss_bytes() -> Option<u64> {
    status_kb("VmRSS:")
}

/// Memory the kernel says is available for new allocations (MemAvailable
/// of /proc/meminfo), bytes.
pub fn mem_available_bytes() -> Option<u64> {
    proc_kb("/proc/meminfo", "MemAvailable:")
}

/// A `/proc/self/status` field, as bytes.
fn status_kb(key: &str) -> Option<u64> {
    proc_kb("/proc/self/status", key)
}

/// The `KEY: N kB` line of a `/proc` file, as bytes.
fn proc_kb(file: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_rss_is_never_below_what_was_seen() {
        // VmHWM grows as the other tests run: compare against bounds.
        let vm_hwm = status_kb("VmHWM:").unwrap();
        assert!(peak_rss_bytes(None).unwrap() >= vm_hwm);
        let above = vm_hwm + (1 << 40);
        assert_eq!(peak_rss_bytes(Some(above)), Some(above));
        assert!(peak_rss_bytes(Some(1)).unwrap() >= vm_hwm);
    }

    #[test]
    fn sleep_until_never_wakes_early() {
        for _ in 0..20 {
            let deadline = mono_ns() + 200_000;
            sleep_until(deadline, || false);
            assert!(mono_ns() >= deadline);
        }
    }

    #[test]
    fn refused_realtime_is_reported_not_fatal() {
        // CPUs 1000 and 100000 do not exist, so pinning must be refused.
        let g = setup_realtime(&RealtimeRequest {
            fifo_priority: None,
            cpu: Some(100_000),
            lock_memory: false,
            cpu_latency_zero: false,
        });
        assert!(!g.pinned);
        assert_eq!(g.refusals.len(), 1, "{:?}", g.refusals);
        assert!(pin_to_cpu(1000).is_err());
    }

    #[test]
    fn what_a_process_was_not_given_is_read_back_as_refused() {
        // This test runs SCHED_OTHER, and on no machine of ours has CPU 1023
        // alone: both are refusals, said once each.
        let me = std::process::id();
        let asked = ChildRealtime {
            cpu: Some(1023),
            fifo_priority: Some(7),
        };
        let g = asked.granted(me);
        assert!(!g.fifo && !g.pinned);
        assert_eq!(g.refusals.len(), 2, "{:?}", g.refusals);
        assert!(g.refusals[1].starts_with("SCHED_FIFO priority 7 refused"));
        // Nothing asked, nothing refused.
        assert!(ChildRealtime::default().granted(me).refusals.is_empty());
    }
}
