//! What the machine did during a run, sampled by the launcher: hypervisor
//! steal time per CPU (/proc/stat) and the controller's involuntary context
//! switches (/proc/PID/status), every [`SAMPLE_PERIOD`]. The samples feed
//! [`npd_common::causes::classify`].
//!
//! This runs in `npd run`'s own process, never in the plant or the
//! controller: reading /proc is I/O and has no place on the real-time path.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use npd_common::causes::MachineSample;
use npd_ipc::rt::mono_ns;

/// How often the sampler looks.
pub const SAMPLE_PERIOD: Duration = Duration::from_millis(5);

/// Steal time of `cpu` (or of all CPUs for `None`) so far, ns, from the text
/// of /proc/stat. /proc/stat counts in USER_HZ ticks.
pub fn steal_ns(proc_stat: &str, cpu: Option<usize>, ticks_per_s: u64) -> Option<u64> {
    let name = cpu.map_or_else(|| "cpu".to_owned(), |c| format!("cpu{c}"));
    let line = proc_stat
        .lines()
        .find(|l| l.split_whitespace().next() == Some(name.as_str()))?;
    // cpuN user nice system idle iowait irq softirq steal ...
    let steal: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    Some(steal * 1_000_000_000 / ticks_per_s.max(1))
}

/// Involuntary context switches of the process's main thread, from the text
/// of /proc/PID/status.
pub fn involuntary_switches(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("nonvoluntary_ctxt_switches:"))?
        .trim()
        .parse()
        .ok()
}

/// Whether the process's main thread is asleep in the kernel (`S`
/// sleeping or `D` uninterruptible), from the `State:` line of the text of
/// /proc/PID/status; `None` without one.
pub fn asleep(status: &str) -> Option<bool> {
    let state = status.lines().find_map(|l| l.strip_prefix("State:"))?;
    Some(matches!(state.trim_start().chars().next()?, 'S' | 'D'))
}

/// CPU time and run delay of a thread so far, ns, from the text of
/// /proc/PID/schedstat.
pub fn schedstat(text: &str) -> Option<(u64, u64)> {
    let mut f = text.split_whitespace().map(|x| x.parse::<u64>().ok());
    Some((f.next()??, f.next()??))
}

/// A running sampler; [`Sampler::finish`] stops it and returns its samples.
pub struct Sampler {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Vec<MachineSample>>,
}

impl Sampler {
    /// Starts sampling the CPUs of the plant and the controller (`None`: not
    /// pinned, all CPUs) and the process whose pid is in `controller_pid`
    /// (0: none yet; a restarted controller's pid is written there).
    pub fn start(
        plant_cpu: Option<usize>,
        controller_cpu: Option<usize>,
        controller_pid: Arc<AtomicU32>,
        plant_pid: Arc<AtomicU32>,
    ) -> Sampler {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        // SAFETY: sysconf has no preconditions.
        let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
        let thread = std::thread::spawn(move || {
            let mut samples = Vec::with_capacity(1 << 16);
            // Counts of earlier controller processes, so that they only
            // rise across a restart: [switches, cpu, run delay].
            let (mut pid_seen, mut base, mut last) = (0u32, [0u64; 3], [0u64; 3]);
            // Samples that read the controller's state, and found it asleep.
            let (mut seen, mut asleep_seen) = (0u64, 0u64);
            while !flag.load(Ordering::Relaxed) {
                let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
                let pid = controller_pid.load(Ordering::Relaxed);
                if pid != pid_seen {
                    for i in 0..3 {
                        base[i] += last[i];
                    }
                    last = [0; 3];
                    pid_seen = pid;
                }
                if pid != 0 {
                    let read = |f: &str| std::fs::read_to_string(format!("/proc/{pid}/{f}")).ok();
                    let status = read("status");
                    if let Some(n) = status.as_deref().and_then(involuntary_switches) {
                        last[0] = n;
                    }
                    if let Some(a) = status.as_deref().and_then(asleep) {
                        seen += 1;
                        asleep_seen += u64::from(a);
                    }
                    if let Some((cpu, delay)) = read("schedstat").as_deref().and_then(schedstat) {
                        last[1] = cpu;
                        last[2] = delay;
                    }
                }
                let (mut plant_delay, mut plant_switches) = (0, 0);
                let ppid = plant_pid.load(Ordering::Relaxed);
                if ppid != 0 {
                    let read = |f: &str| std::fs::read_to_string(format!("/proc/{ppid}/{f}")).ok();
                    plant_switches = read("status")
                        .as_deref()
                        .and_then(involuntary_switches)
                        .unwrap_or(0);
                    plant_delay = read("schedstat")
                        .as_deref()
                        .and_then(schedstat)
                        .map_or(0, |(_, d)| d);
                }
                samples.push(MachineSample {
                    mono_ns: mono_ns(),
                    plant_cpu_steal_ns: steal_ns(&stat, plant_cpu, ticks).unwrap_or(0),
                    controller_cpu_steal_ns: steal_ns(&stat, controller_cpu, ticks).unwrap_or(0),
                    controller_involuntary_switches: base[0] + last[0],
                    controller_cpu_ns: base[1] + last[1],
                    controller_run_delay_ns: base[2] + last[2],
                    plant_run_delay_ns: plant_delay,
                    plant_involuntary_switches: plant_switches,
                    controller_samples: seen,
                    controller_asleep_samples: asleep_seen,
                });
                std::thread::sleep(SAMPLE_PERIOD);
            }
            samples
        });
        Sampler { stop, thread }
    }

    /// Stops the sampler and returns what it saw, in time order.
    pub fn finish(self) -> Vec<MachineSample> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_the_eighth_number_of_the_cpus_line_in_ticks() {
        let stat = "cpu  206897 0 31261 38218 561 0 187 488 0 0\n\
                    cpu0 103659 0 15181 19512 179 0 13 247 0 0\n\
                    cpu1 103238 0 16080 18705 381 0 173 240 0 0\n\
                    intr 1 2 3\n";
        assert_eq!(steal_ns(stat, Some(0), 100), Some(2_470_000_000));
        assert_eq!(steal_ns(stat, Some(1), 100), Some(2_400_000_000));
        assert_eq!(steal_ns(stat, None, 100), Some(4_880_000_000));
        assert_eq!(steal_ns(stat, Some(2), 100), None);
    }

    #[test]
    fn involuntary_switches_are_read_from_the_status_file() {
        let status = "Name:\tnpd\nvoluntary_ctxt_switches:\t120\nnonvoluntary_ctxt_switches:\t7\n";
        assert_eq!(involuntary_switches(status), Some(7));
        assert_eq!(involuntary_switches("Name:\tnpd\n"), None);
    }

    #[test]
    fn asleep_is_read_from_the_state_line() {
        assert_eq!(asleep("Name:\tpy\nState:\tS (sleeping)\n"), Some(true));
        assert_eq!(asleep("State:\tD (disk sleep)\n"), Some(true));
        assert_eq!(asleep("State:\tR (running)\n"), Some(false));
        assert_eq!(asleep("State:\tT (stopped)\n"), Some(false));
        assert_eq!(asleep("Name:\tpy\n"), None);
    }

    #[test]
    fn schedstat_is_cpu_time_then_run_delay() {
        assert_eq!(schedstat("1586724 2048 1\n"), Some((1_586_724, 2048)));
        assert_eq!(schedstat("garbage"), None);
    }

    #[test]
    fn the_sampler_sees_this_machine() {
        let pid = Arc::new(AtomicU32::new(std::process::id()));
        let s = Sampler::start(Some(0), None, pid.clone(), pid);
        // 100 periods: room for a stall of the VM (the thread may start late).
        std::thread::sleep(Duration::from_millis(500));
        let samples = s.finish();
        assert!(samples.len() >= 3, "{}", samples.len());
        assert!(samples.windows(2).all(|w| w[0].mono_ns < w[1].mono_ns));
        assert!(samples.windows(2).all(|w| {
            w[0].controller_cpu_steal_ns <= w[1].controller_cpu_steal_ns
                && w[0].controller_cpu_ns <= w[1].controller_cpu_ns
        }));
        // This test's process has run, so its main thread has CPU time.
        assert!(samples.last().unwrap().controller_cpu_ns > 0);
    }
}
