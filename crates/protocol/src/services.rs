//! Service names, the per-run iceoryx2 namespace, and one opener per service,
//! so that every process opens each service with identical settings.
//!
//! Each run gets its own [`RunId`]. The id goes into the iceoryx2 file
//! prefix and root directory as well as the service names, so two runs on
//! one machine share nothing, and a run's files can be found and removed
//! after it, or after a crash.

use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::wire::{Event, JointState, StepReport, Torque};

/// Errors of opening the loop's services.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A run id with characters that cannot go into file names.
    #[error("invalid run id {0:?}: use 1-48 characters from [A-Za-z0-9_-]")]
    InvalidRunId(String),
    /// iceoryx2 refused (node, service or port creation).
    #[error("iceoryx2: {what}: {message}")]
    Iceoryx {
        /// What was being opened.
        what: String,
        /// iceoryx2's error.
        message: String,
    },
}

fn iox<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> ServiceError {
    let what = what.into();
    move |e| ServiceError::Iceoryx {
        what,
        message: format!("{e:?}"),
    }
}

/// Identifies one run of the loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId(String);

impl RunId {
    /// Validates a user-given id (from `--run-id`).
    pub fn new(s: &str) -> Result<RunId, ServiceError> {
        let ok = (1..=48).contains(&s.len())
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok {
            Ok(RunId(s.to_owned()))
        } else {
            Err(ServiceError::InvalidRunId(s.to_owned()))
        }
    }

    /// A fresh id: process id and the monotonic clock, unique on this machine.
    pub fn unique() -> RunId {
        RunId(format!(
            "r{}x{}",
            std::process::id(),
            monotonic_ns() % 1_000_000_000_000
        ))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// CLOCK_MONOTONIC, ns (the clock of `npd_realtime::rt::mono_ns`, which
/// depends on this crate).
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to write.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Default directory under which every run keeps its iceoryx2 root.
pub const RUNS_ROOT: &str = "/tmp/npd-rt";

/// Directory of the runs' iceoryx2 roots: `NPD_RUNS_ROOT` if set, else
/// [`RUNS_ROOT`]. Runs under different roots never clean up each other's
/// files (tests use this to stay independent of runs in parallel).
pub fn runs_root() -> std::path::PathBuf {
    std::env::var_os(crate::names::env::RUNS_ROOT).map_or_else(|| RUNS_ROOT.into(), Into::into)
}

/// The prefix of every shared-memory file of a run (in /dev/shm).
pub fn shm_prefix(run: &RunId) -> String {
    format!("npd_{run}_")
}

/// The iceoryx2 root directory of a run.
pub fn root_dir(run: &RunId) -> std::path::PathBuf {
    runs_root().join(run.as_str())
}

/// The iceoryx2 configuration of a run: its own file prefix and root.
pub fn iox_config(run: &RunId) -> Result<Config, ServiceError> {
    let mut c = Config::default();
    c.global.prefix = FileName::new(shm_prefix(run).as_bytes()).map_err(iox("file prefix"))?;
    let root = format!("{}/", root_dir(run).display());
    c.global
        .set_root_path(&Path::new(root.as_bytes()).map_err(iox("root path"))?);
    Ok(c)
}

/// Creates a node of a run, with iceoryx2's own signal handling off (each
/// process handles SIGINT/SIGTERM itself).
pub fn create_node(run: &RunId, name: &str) -> Result<Node<ipc::Service>, ServiceError> {
    let config = iox_config(run)?;
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(iox("node name"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(iox(format!("creating node {name}")))?;
    restrict_run_files(run);
    Ok(node)
}

/// Makes every file of the run owner-only: its shared-memory files in
/// /dev/shm and its iceoryx2 root (and the runs root above it). iceoryx2 0.10
/// creates its global management segment (a node counter, `*.global_mgmt`)
/// with mode 0666, with no setting to change it (`enable_global_access(true)`
/// is fixed in its code), and its directories with 0750; everything else it
/// creates is 0600 or 0400 already. Each process calls this after creating
/// its node and after opening its services; files of another owner are left
/// alone (chmod would fail on them anyway).
pub fn restrict_run_files(run: &RunId) {
    let prefix = shm_prefix(run);
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for entry in dir.flatten() {
            if entry.file_name().to_string_lossy().starts_with(&prefix) {
                owner_only(&entry.path());
            }
        }
    }
    owner_only(&runs_root());
    owner_only(&root_dir(run));
}

fn owner_only(path: &std::path::Path) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    if let Ok(meta) = std::fs::symlink_metadata(path)
        && !meta.file_type().is_symlink()
        && meta.uid() == me
        && meta.mode() & 0o077 != 0
    {
        let mode = meta.mode() & 0o7700;
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode));
    }
}

/// How old a zero-sized shared-memory file of a run must be to count as
/// abandoned: its creator sizes it right after creating it.
const ABANDONED_SEGMENT_AGE: Duration = Duration::from_secs(1);

/// The run's files in /dev/shm (those with its [`shm_prefix`]).
fn shm_files(run: &RunId) -> std::io::Result<Vec<std::fs::DirEntry>> {
    let prefix = shm_prefix(run);
    Ok(std::fs::read_dir("/dev/shm")?
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect())
}

/// The run's shared-memory files of size zero, each with its age.
fn zero_sized_segments(run: &RunId) -> Vec<(std::path::PathBuf, Duration)> {
    let files = shm_files(run).unwrap_or_default();
    files
        .into_iter()
        .filter_map(|e| {
            let meta = e.metadata().ok().filter(|m| m.len() == 0)?;
            let age = meta.modified().ok()?.elapsed().unwrap_or_default();
            Some((e.path(), age))
        })
        .collect()
}

/// Removes the run's shared-memory files that were made but never sized,
/// as a process killed between the two steps leaves them. iceoryx2 0.10
/// waits with no timeout for such a segment to be sized when it opens it
/// (the zero-size case of its POSIX dynamic storage's open), so cleaning up
/// the dead node that made it would hang. One younger than
/// [`ABANDONED_SEGMENT_AGE`] may be a live creator's: it is given that age
/// first, and left if it was sized meanwhile.
fn remove_abandoned_segments(run: &RunId) {
    let found = zero_sized_segments(run);
    if let Some(youngest) = found.iter().map(|(_, age)| *age).min() {
        std::thread::sleep(ABANDONED_SEGMENT_AGE.saturating_sub(youngest));
    }
    for (path, age) in zero_sized_segments(run) {
        if age >= ABANDONED_SEGMENT_AGE {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Removes what dead nodes of a run left behind; returns how many were
/// cleaned. Segments their processes made but never sized go first
/// ([`remove_abandoned_segments`]).
pub fn remove_stale_nodes(run: &RunId) -> Result<u64, ServiceError> {
    remove_abandoned_segments(run);
    let config = iox_config(run)?;
    let mut cleaned = 0;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            let _id = *view.id();
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing nodes"))?;
    Ok(cleaned)
}

/// True while a node named `name` of the run is alive. A peer that falls
/// silent but whose node lives is slow or stopped, not gone (in lockstep
/// the plant may wait up to the liveness timeout on each publish for a slow
/// recorder, so silence alone does not tell).
pub fn node_alive(run: &RunId, name: &str) -> bool {
    !live_nodes_named(run, name).is_empty()
}

/// The pid of the process holding the live node of the run named `name`
/// (iceoryx2's node ids carry it), if there is one.
pub fn node_pid(run: &RunId, name: &str) -> Option<u32> {
    live_nodes_named(run, name)
        .first()
        .and_then(|id| id.pid::<ipc::Service>().ok())
        .and_then(|p| u32::try_from(p.value()).ok())
}

/// Whether the run has, or had, a node named `name`: a live one, or a dead
/// one not yet cleaned up (a process that opened its node and died).
pub fn node_seen(run: &RunId, name: &str) -> bool {
    let Ok(config) = iox_config(run) else {
        return false;
    };
    let mut seen = false;
    let named = |d: &Option<iceoryx2::node::NodeDetails>| {
        d.as_ref().is_some_and(|d| d.name().as_str() == name)
    };
    let _ = Node::<ipc::Service>::list(&config, |state| {
        seen |= match &state {
            NodeState::Alive(view) => named(view.details()),
            NodeState::Dead(view) => named(view.details()),
            _ => false,
        };
        CallbackProgression::Continue
    });
    seen
}

/// The ids of the live nodes of the run named `name`.
fn live_nodes_named(run: &RunId, name: &str) -> Vec<iceoryx2::identifiers::UniqueNodeId> {
    let Ok(config) = iox_config(run) else {
        return Vec::new();
    };
    let mut nodes = Vec::new();
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
        {
            nodes.push(*view.id());
        }
        CallbackProgression::Continue
    });
    nodes
}

/// Number of live nodes of a run.
pub fn alive_nodes(run: &RunId) -> Result<usize, ServiceError> {
    let config = iox_config(run)?;
    let mut alive = 0;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing nodes"))?;
    Ok(alive)
}

/// Removes every file of a run (call when none of its nodes is alive):
/// stale node resources, the shared-memory files with the run's prefix
/// (iceoryx2 keeps a global management segment by design), and the root.
pub fn remove_run_files(run: &RunId) -> std::io::Result<()> {
    let _ = remove_stale_nodes(run);
    for entry in shm_files(run)? {
        let _ = std::fs::remove_file(entry.path());
    }
    match std::fs::remove_dir_all(root_dir(run)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// True while some process on this machine was started with `--run-id RUN`
/// (a run that is starting has processes before it has live nodes).
pub fn run_has_processes(run: &RunId) -> bool {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return false;
    };
    let arg = format!("\0{run}\0");
    procs.flatten().any(|e| {
        e.file_name()
            .to_string_lossy()
            .bytes()
            .all(|b| b.is_ascii_digit())
            && std::fs::read(e.path().join("cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&arg))
    })
}

/// Called by each process after dropping its node: the last one out removes
/// the run's files, so a loop started by hand leaves nothing behind either.
pub fn leave_run(run: &RunId) {
    // A peer that is still starting has a process but no node yet.
    if alive_nodes(run).is_ok_and(|n| n == 0) && !run_has_processes_besides_me(run) {
        let _ = remove_run_files(run);
    }
}

fn run_has_processes_besides_me(run: &RunId) -> bool {
    let me = std::process::id().to_string();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return false;
    };
    let arg = format!("\0{run}\0");
    procs.flatten().any(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        name != me
            && name.bytes().all(|b| b.is_ascii_digit())
            && std::fs::read(e.path().join("cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&arg))
    })
}

/// Finds runs whose processes are all gone (crashed earlier runs) and removes
/// their files. Returns the ids cleaned.
pub fn remove_stale_runs() -> Vec<RunId> {
    let mut cleaned = Vec::new();
    let Ok(dir) = std::fs::read_dir(runs_root()) else {
        return cleaned;
    };
    for entry in dir.flatten() {
        let Ok(run) = RunId::new(&entry.file_name().to_string_lossy()) else {
            continue;
        };
        if run_has_processes(&run) {
            continue;
        }
        let _ = remove_stale_nodes(&run);
        if alive_nodes(&run).is_ok_and(|n| n == 0) && remove_run_files(&run).is_ok() {
            cleaned.push(run);
        }
    }
    cleaned
}

/// Depth of the subscriber queues the recorder reads: 4 s of messages at
/// 1 kHz. If the recorder stalls longer, in real time the plant's publish
/// finds the queue full and drops the message for it (counted in the plant's
/// `recorder_drops`); the recorder sees the seq gap, reports it as a
/// `recorder_gap` event and fails, and `npd run` exits 4.
pub const RECORDER_QUEUE: usize = 4096;

/// Queue depth of the controller's and plant's own subscribers: they take the
/// newest message, older ones are stale.
pub const LOOP_QUEUE: usize = 8;

/// The service names of a run.
#[derive(Debug, Clone)]
pub struct ServiceNames {
    /// x_k, plant → controller, recorder.
    pub state: ServiceName,
    /// τ_k, controller → plant, recorder. One publisher only.
    pub torque: ServiceName,
    /// Step reports, plant → recorder.
    pub step: ServiceName,
    /// Events, any → recorder, controller.
    pub events: ServiceName,
    /// Wake-up of the controller ("a state is ready").
    pub state_ready: ServiceName,
    /// Wake-up of the plant ("a torque is ready").
    pub torque_ready: ServiceName,
}

impl ServiceNames {
    /// The names of `run`.
    pub fn of(run: &RunId) -> Result<ServiceNames, ServiceError> {
        let n = |s: &str| {
            ServiceName::new(&format!("npd/{run}/{s}")).map_err(iox(format!("service name {s}")))
        };
        Ok(ServiceNames {
            state: n("state")?,
            torque: n("torque")?,
            step: n("step")?,
            events: n("events")?,
            state_ready: n("state_ready")?,
            torque_ready: n("torque_ready")?,
        })
    }
}

/// A pub-sub service of the loop.
pub type Topic<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An event service of the loop.
pub type Wakeup = event::PortFactory<ipc::Service>;

fn topic<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    max_publishers: usize,
) -> Result<Topic<T>, ServiceError> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .max_publishers(max_publishers)
        .max_subscribers(4)
        .max_nodes(8)
        .history_size(0)
        .subscriber_max_buffer_size(RECORDER_QUEUE)
        .subscriber_max_borrowed_samples(2)
        // A full queue must never silently overwrite a recorded message.
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(iox(format!("opening {name}")))
}

fn wakeup(node: &Node<ipc::Service>, name: &ServiceName) -> Result<Wakeup, ServiceError> {
    node.service_builder(name)
        .event()
        .max_notifiers(2)
        .max_listeners(2)
        .max_nodes(8)
        .open_or_create()
        .map_err(iox(format!("opening {name}")))
}

/// All services of a run, opened with the same settings by every process.
#[derive(Debug)]
pub struct LoopServices {
    /// x_k.
    pub state: Topic<JointState>,
    /// τ_k: exactly one publisher may exist, so no second process can inject torques.
    pub torque: Topic<Torque>,
    /// Step reports.
    pub step: Topic<StepReport>,
    /// Events.
    pub events: Topic<Event>,
    /// Controller wake-up.
    pub state_ready: Wakeup,
    /// Plant wake-up.
    pub torque_ready: Wakeup,
}

impl LoopServices {
    /// Opens (or creates) every service of `run` on `node`.
    pub fn open(node: &Node<ipc::Service>, run: &RunId) -> Result<LoopServices, ServiceError> {
        let n = ServiceNames::of(run)?;
        let services = LoopServices {
            state: topic(node, &n.state, 1)?,
            torque: topic(node, &n.torque, 1)?,
            step: topic(node, &n.step, 1)?,
            events: topic(node, &n.events, 4)?,
            state_ready: wakeup(node, &n.state_ready)?,
            torque_ready: wakeup(node, &n.torque_ready)?,
        };
        restrict_run_files(run);
        Ok(services)
    }
}

/// Creates a publisher that never blocks longer than `patience` on a full
/// subscriber queue: it then drops the message for that subscriber and
/// `send` reports fewer deliveries. Zero patience: drop at once (real time).
pub fn publisher<T: std::fmt::Debug + ZeroCopySend + 'static>(
    topic: &Topic<T>,
    patience: Duration,
) -> Result<iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>, ServiceError> {
    topic
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .set_backpressure_handler(move |info: &BackpressureInfo| {
            if info.elapsed_time >= patience {
                BackpressureAction::DiscardData
            } else {
                BackpressureAction::Retry
            }
        })
        .create()
        .map_err(iox("creating publisher"))
}

/// The subscriber ports that a publisher of the plant may wait for (in
/// lockstep): the recorder's, learnt once its node is up. Anyone else's full
/// queue (a hung controller's) drops the message at once.
pub type WaitFor = std::sync::Arc<std::sync::OnceLock<Vec<u128>>>;

/// Like [`publisher`], but waits (up to `patience`) only for the subscriber
/// ports in `wait_for`; until it is set, and for every other port, a full
/// queue drops the message at once.
pub fn publisher_waiting_for<T: std::fmt::Debug + ZeroCopySend + 'static>(
    topic: &Topic<T>,
    patience: Duration,
    wait_for: WaitFor,
) -> Result<iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>, ServiceError> {
    topic
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .set_backpressure_handler(move |info: &BackpressureInfo| {
            let waits = wait_for
                .get()
                .is_some_and(|ports| ports.contains(&info.receiver_port_id));
            if waits && info.elapsed_time < patience {
                BackpressureAction::Retry
            } else {
                BackpressureAction::DiscardData
            }
        })
        .create()
        .map_err(iox("creating publisher"))
}

/// The subscriber port ids, on `topic`, of the live nodes of the run named
/// `name`.
pub fn subscriber_ports_of_node<T: std::fmt::Debug + ZeroCopySend + 'static>(
    run: &RunId,
    topic: &Topic<T>,
    name: &str,
) -> Vec<u128> {
    use iceoryx2::service::port_factory::PortFactory;
    let nodes = live_nodes_named(run, name);
    let mut ports = Vec::new();
    topic.dynamic_config().list_subscribers(|d| {
        if nodes.contains(&d.node_id) {
            ports.push(d.subscriber_id.value());
        }
        CallbackProgression::Continue
    });
    ports
}

/// Creates a subscriber with a queue of `depth` messages.
pub fn subscriber<T: std::fmt::Debug + ZeroCopySend + 'static>(
    topic: &Topic<T>,
    depth: usize,
) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>, ServiceError> {
    topic
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(iox("creating subscriber"))
}

/// Number of subscribers currently connected to a topic.
pub fn subscribers_of<T: std::fmt::Debug + ZeroCopySend + 'static>(topic: &Topic<T>) -> usize {
    use iceoryx2::service::port_factory::PortFactory;
    topic.dynamic_config().number_of_subscribers()
}

/// Number of publishers currently connected to a topic.
pub fn publishers_of<T: std::fmt::Debug + ZeroCopySend + 'static>(topic: &Topic<T>) -> usize {
    use iceoryx2::service::port_factory::PortFactory;
    topic.dynamic_config().number_of_publishers()
}

/// Nodes that have a subscriber on a topic (one entry per subscriber).
pub fn subscriber_nodes_of<T: std::fmt::Debug + ZeroCopySend + 'static>(
    topic: &Topic<T>,
) -> Vec<iceoryx2::identifiers::UniqueNodeId> {
    use iceoryx2::service::port_factory::PortFactory;
    let mut nodes = Vec::new();
    topic.dynamic_config().list_subscribers(|d| {
        nodes.push(d.node_id);
        CallbackProgression::Continue
    });
    nodes
}
