//! What the machine did during a run, sampled by the launcher: hypervisor
//! steal time per CPU (/proc/stat) and the controller's involuntary context
//! switches (/proc/PID/status), every [`SAMPLE_PERIOD`]. The samples feed
//! [`npd_analysis::causes::classify`].
//!
//! This runs in `npd run`'s own process, never in the plant or the
//! controller: reading /proc is I/O and has no place on the real-time path.
//!
//! The samples go to a file as they are taken ([`SampleFile`]: 80 bytes
//! each, about 58 MB an hour), never into memory: a run of hours keeps the
//! launcher's memory flat. The file is unlinked as soon as it is created, so
//! it is gone with the process whatever happens; the miss causes read back,
//! in one pass, only the samples around the misses
//! ([`npd_analysis::causes::evidence`]).

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::causes::MachineSample;
use npd_realtime::rt::mono_ns;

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

/// Fields of a [`MachineSample`], in the order a [`SampleFile`] stores them.
const FIELDS: usize = 10;

fn encode(s: &MachineSample) -> [u8; FIELDS * 8] {
    let f = [
        s.mono_ns,
        s.plant_cpu_steal_ns,
        s.controller_cpu_steal_ns,
        s.controller_involuntary_switches,
        s.controller_cpu_ns,
        s.controller_run_delay_ns,
        s.plant_run_delay_ns,
        s.plant_involuntary_switches,
        s.controller_samples,
        s.controller_asleep_samples,
    ];
    let mut out = [0u8; FIELDS * 8];
    for (chunk, v) in out.chunks_exact_mut(8).zip(f) {
        chunk.copy_from_slice(&v.to_le_bytes());
    }
    out
}

fn decode(b: &[u8; FIELDS * 8]) -> MachineSample {
    let f: [u64; FIELDS] =
        std::array::from_fn(|i| u64::from_le_bytes(b[i * 8..i * 8 + 8].try_into().expect("8")));
    MachineSample {
        mono_ns: f[0],
        plant_cpu_steal_ns: f[1],
        controller_cpu_steal_ns: f[2],
        controller_involuntary_switches: f[3],
        controller_cpu_ns: f[4],
        controller_run_delay_ns: f[5],
        plant_run_delay_ns: f[6],
        plant_involuntary_switches: f[7],
        controller_samples: f[8],
        controller_asleep_samples: f[9],
    }
}

/// The samples of a run, in time order, in an unlinked file: read them
/// back with [`SampleFile::samples`], one at a time.
#[derive(Debug)]
pub struct SampleFile {
    file: File,
    count: u64,
}

impl SampleFile {
    /// A new, empty file in `dir`, unlinked at once (it lives as long as
    /// this handle).
    pub fn create(dir: &Path) -> std::io::Result<SampleFile> {
        let path = dir.join(format!(".npd-machine-samples.{}", std::process::id()));
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)?;
        std::fs::remove_file(&path)?;
        Ok(SampleFile { file, count: 0 })
    }

    /// Samples stored.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// No sample stored.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The samples, from the first, read as the iterator goes; it ends
    /// early if the file cannot be read.
    pub fn samples(&self) -> impl Iterator<Item = MachineSample> + '_ {
        let mut f = &self.file;
        let ok = f.rewind().is_ok();
        let mut r = BufReader::with_capacity(1 << 16, f);
        let mut left = if ok { self.count } else { 0 };
        std::iter::from_fn(move || {
            if left == 0 {
                return None;
            }
            left -= 1;
            let mut b = [0u8; FIELDS * 8];
            r.read_exact(&mut b).ok()?;
            Some(decode(&b))
        })
    }

    /// Every sample, in memory (for short runs and tests).
    pub fn to_vec(&self) -> Vec<MachineSample> {
        self.samples().collect()
    }
}

/// A running sampler; [`Sampler::finish`] stops it and returns its samples.
pub struct Sampler {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<std::io::Result<SampleFile>>,
}

impl Sampler {
    /// Starts sampling the CPUs of the plant and the controller (`None`: not
    /// pinned, all CPUs) and the process whose pid is in `controller_pid`
    /// (0: none yet; a restarted controller's pid is written there), into a
    /// [`SampleFile`] in `dir`.
    pub fn start(
        dir: &Path,
        plant_cpu: Option<usize>,
        controller_cpu: Option<usize>,
        controller_pid: Arc<AtomicU32>,
        plant_pid: Arc<AtomicU32>,
    ) -> std::io::Result<Sampler> {
        let store = SampleFile::create(dir)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        // SAFETY: sysconf has no preconditions.
        let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
        let thread = std::thread::spawn(move || {
            let mut store = store;
            let mut out = BufWriter::new(&store.file);
            let mut count = 0u64;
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
                let sample = MachineSample {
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
                };
                out.write_all(&encode(&sample))?;
                count += 1;
                std::thread::sleep(SAMPLE_PERIOD);
            }
            out.flush()?;
            drop(out);
            store.count = count;
            Ok(store)
        });
        Ok(Sampler { stop, thread })
    }

    /// Stops the sampler and returns what it saw, in time order.
    pub fn finish(self) -> std::io::Result<SampleFile> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the machine sampler panicked")))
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
        let dir = tempfile::tempdir().unwrap();
        let s = Sampler::start(dir.path(), Some(0), None, pid.clone(), pid).unwrap();
        // 100 periods: room for a stall of the VM (the thread may start late).
        std::thread::sleep(Duration::from_millis(500));
        let file = s.finish().unwrap();
        // Unlinked: nothing is left in the directory.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let samples = file.to_vec();
        assert_eq!(samples.len() as u64, file.len());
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

#[cfg(test)]
mod file_tests {
    use super::*;

    #[test]
    fn a_sample_file_gives_back_every_sample_in_order_twice() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = SampleFile::create(dir.path()).unwrap();
        let sample = |k: u64| MachineSample {
            mono_ns: k,
            plant_cpu_steal_ns: k + 1,
            controller_cpu_steal_ns: k + 2,
            controller_involuntary_switches: k + 3,
            controller_cpu_ns: k + 4,
            controller_run_delay_ns: k + 5,
            plant_run_delay_ns: k + 6,
            plant_involuntary_switches: u64::MAX - k,
            controller_samples: k + 7,
            controller_asleep_samples: k / 2,
        };
        {
            let mut w = BufWriter::new(&f.file);
            for k in 0..1000 {
                w.write_all(&encode(&sample(k))).unwrap();
            }
        }
        f.count = 1000;
        let want: Vec<MachineSample> = (0..1000).map(sample).collect();
        assert_eq!(f.to_vec(), want);
        assert_eq!(f.to_vec(), want, "read again from the start");
    }
}
