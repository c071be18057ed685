//! The supervisor of one run: starts the three processes (and the machine
//! sampler), watches them until the plant ends, passes signals on, restarts
//! a dead controller when asked, then winds the run down and cleans up.
//! What it saw goes into [`Findings`]; the summary is made from the files.

use std::path::Path;
use std::process::{Child, ExitStatus};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use npd_analysis::machine::{SampleFile, Sampler};
use npd_model::Config;
use npd_nodes::args::ProcessArgs;
use npd_protocol::run_dir::{Process, RunDir};
use npd_protocol::services::{self, RunId};
use npd_realtime::StopSignal;
use npd_realtime::rt::mono_ns;

use super::args::{MAX_RESTARTS, RunArgs};
use super::children::{
    ExternalController, LiveView, end_group, group_members, signal_child, signal_group, spawn,
    spawn_controller, spawn_recorder, wait_with_timeout,
};
use super::summarise::{describe, read_json};
use super::verdict::Findings;

/// How long a controller gets to end by itself after the plant ended.
const CONTROLLER_EXIT_GRACE: Duration = Duration::from_secs(5);

/// The same for a controller not in the loop at the end (see
/// [`Supervisor::controller_exit_grace`]).
const ABSENT_CONTROLLER_EXIT_GRACE: Duration = Duration::from_secs(1);

/// The exit statuses of the three processes, in the order plant,
/// controller, recorder.
pub type Statuses = [ExitStatus; 3];

/// The children of one run and what the supervisor learned of them.
pub struct Supervisor<'a> {
    args: &'a RunArgs,
    run_id: RunId,
    pargs: ProcessArgs,
    /// The user's controller program, if any.
    pub external: Option<ExternalController>,
    outputs: Vec<JoinHandle<()>>,
    /// The signal latch of `npd run` itself.
    pub stop: StopSignal,
    controller: Child,
    recorder: Child,
    plant: Child,
    sampler: Option<Sampler>,
    controller_pid: Arc<AtomicU32>,
    /// Every pid the machine sampler followed as the controller.
    pub sampled_pids: Vec<u32>,
    /// An external program may be a wrapper: the sampler is moved to the
    /// process that holds the controller's iceoryx2 node once it has one.
    node_pid_found: bool,
    polls: u64,
    forwarded: bool,
    /// What went wrong, and notes.
    pub found: Findings,
    controller_exit: Option<ExitStatus>,
    recorder_exit: Option<ExitStatus>,
    /// Restarts of a dead controller (`--restart-controller`).
    pub restarts: u32,
    /// A controller process failed while the loop ran: its silence is its
    /// own, whatever the miss causes make of the machine meanwhile.
    pub controller_failed: bool,
    /// When the controller's process was dead ([death seen, restart]), for
    /// the miss causes: the machine samples cannot tell a dead process.
    pub controller_dead: Vec<(u64, u64)>,
    /// The external controller ended before it joined the loop, so the
    /// supervisor stopped the plant and the recorder at once (they would
    /// have waited out `startup_timeout_ms` for it).
    pub stopped_at_start: bool,
    /// A controller of this run had opened its node when its process ended
    /// (seen then, alive or dead, before the dead node is cleaned up).
    controller_joined: bool,
}

impl<'a> Supervisor<'a> {
    /// Starts an external controller first (if it cannot start, nothing
    /// else has), then the recorder, the machine sampler and the plant.
    pub fn start(
        args: &'a RunArgs,
        cfg: &Config,
        (run_id, pargs): (RunId, ProcessArgs),
        external: Option<ExternalController>,
        stop: StopSignal,
    ) -> Result<Supervisor<'a>> {
        let mut outputs = Vec::new();
        let controller = spawn_controller(external.as_ref(), &pargs, &mut outputs)?;
        let live = args.live.as_deref().map(|addr| LiveView {
            addr,
            rate_hz: args.live_rate,
            announce: args.announce_live,
        });
        let recorder = spawn_recorder(external.as_ref(), &pargs, live)?;
        let controller_pid = Arc::new(AtomicU32::new(controller.id()));
        let plant_pid = Arc::new(AtomicU32::new(0));
        let sampler = Sampler::start(
            &args.out,
            cfg.runtime.plant_cpu,
            cfg.runtime.controller_cpu,
            controller_pid.clone(),
            plant_pid.clone(),
        )
        .with_context(|| format!("starting the machine sampler in {}", args.out.display()))?;
        let plant = spawn("plant", &pargs)?;
        plant_pid.store(plant.id(), Ordering::Relaxed);
        Ok(Supervisor {
            args,
            sampled_pids: vec![controller.id()],
            node_pid_found: external.is_none(),
            run_id,
            pargs,
            external,
            outputs,
            stop,
            controller,
            recorder,
            plant,
            sampler: Some(sampler),
            controller_pid,
            polls: 0,
            forwarded: false,
            found: Findings::default(),
            controller_exit: None,
            recorder_exit: None,
            restarts: 0,
            controller_failed: false,
            controller_dead: Vec::new(),
            stopped_at_start: false,
            controller_joined: false,
        })
    }

    /// Watches the children every 10 ms until the plant ends; a dead
    /// controller or recorder does not stop the loop (the plant's watchdog
    /// keeps the arm safe, and the loop goes on unrecorded). Returns the
    /// plant's exit status and the machine samples.
    pub fn watch(&mut self, cfg: &Config) -> Result<(ExitStatus, SampleFile)> {
        let mut live = crate::commands::progress::LiveProgress::new(
            crate::commands::progress::wanted(self.args.json),
            &RunDir::new(&self.args.out).log(),
            cfg.loop_.steps(),
            cfg.loop_.rate_hz,
        );
        let plant_status = loop {
            live.tick();
            if let Some(s) = self.plant.try_wait()? {
                break s;
            }
            self.forward_signal();
            self.polls += 1;
            self.follow_controller_node();
            self.check_controller()?;
            self.stop_if_the_controller_never_joined();
            self.check_recorder()?;
            std::thread::sleep(Duration::from_millis(10));
        };
        let machine = self
            .sampler
            .take()
            .expect("the sampler runs until the plant ends")
            .finish()
            .context("storing the machine sampler's samples")?;
        live.finish();
        if !plant_status.success() && !self.stopped_at_start {
            self.found
                .plant
                .push(format!("the plant {}", describe(plant_status)));
        }
        Ok((plant_status, machine))
    }

    /// The terminal's Ctrl-C reaches npd's own three already; a signal
    /// sent to npd alone is passed on, the plant first so it ends the run,
    /// and to an external controller's whole group (it is not in the
    /// terminal's foreground group).
    fn forward_signal(&mut self) {
        let Some(sig) = self.stop.signal() else {
            return;
        };
        if self.forwarded {
            return;
        }
        signal_child(&self.plant, sig);
        if self.external.is_some() {
            signal_group(&self.controller, sig);
        } else {
            signal_child(&self.controller, sig);
        }
        signal_child(&self.recorder, sig);
        self.forwarded = true;
    }

    /// Every poll for the first 2 s, then every ~100 ms (listing the nodes
    /// reads the run's iceoryx2 root): a program that never names a node
    /// `controller` is looked for all run. Early and often, so that a
    /// controller that opens its node and soon dies is known to have joined.
    fn follow_controller_node(&mut self) {
        if self.node_pid_found || (self.polls > 200 && self.polls % 10 != 1) {
            return;
        }
        if let Some(pid) = services::node_pid(&self.run_id, "controller") {
            self.node_pid_found = true;
            if pid != self.controller.id() {
                self.controller_pid.store(pid, Ordering::Relaxed);
                self.sampled_pids.push(pid);
            }
        }
    }

    /// A controller that ended: status 0 is its normal end (it answered the
    /// last state, or the plant stopped), anything else a fault, restarted
    /// with `--restart-controller`.
    fn check_controller(&mut self) -> Result<()> {
        if self.controller_exit.is_some() {
            return Ok(());
        }
        let Some(s) = self.controller.try_wait()? else {
            return Ok(());
        };
        // Sticky: a restarted controller that dies before it joins does not
        // make a loop that ran one that never started.
        self.controller_joined |= self.external.is_none()
            || self.node_pid_found
            || services::node_seen(&self.run_id, "controller");
        if !s.success() {
            self.controller_died(s);
        }
        let args = self.args;
        if !s.success()
            && args.restart_controller
            && !self.stop.raised()
            && self.restarts < MAX_RESTARTS
        {
            self.restart_controller()?;
        } else {
            self.controller_exit = Some(s);
        }
        Ok(())
    }

    /// An external controller that ended without ever opening its node
    /// cannot have started the loop (the plant steps only once the
    /// controller's torque publisher is there): the plant and the recorder
    /// are stopped now, not after `startup_timeout_ms`.
    fn stop_if_the_controller_never_joined(&mut self) {
        let Some(status) = self.controller_exit else {
            return;
        };
        // Joined: its node was seen, or the plant found every peer (a node
        // of another name); or it may still: a process of its group lives
        // on (a wrapper that started the controller and exited 0).
        if self.stopped_at_start
            || self.controller_joined
            || RunDir::new(&self.args.out).peers_joined().exists()
            || !group_members(self.controller.id()).is_empty()
        {
            return;
        }
        self.stopped_at_start = true;
        self.found.controller.push(format!(
            "the external controller ended before it joined the loop (it never opened its iceoryx2 node `controller`), so the run was stopped{}",
            if status.success() { " (status 0)" } else { "" }
        ));
        // The recorder is stopped once it has opened its log (see
        // `recorder_status`): stopped before, it would leave none.
        signal_child(&self.plant, libc::SIGTERM);
    }

    /// After [`Self::stop_if_the_controller_never_joined`]: the recorder,
    /// which would wait `startup_timeout_ms` for the plant's first message,
    /// is stopped as soon as its log exists (or within 5 s).
    fn stop_the_recorder_at_start(&mut self) -> Result<()> {
        let log = RunDir::new(&self.args.out).log();
        let end = Instant::now() + Duration::from_secs(5);
        while !log.exists() && Instant::now() < end && self.recorder.try_wait()?.is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        signal_child(&self.recorder, libc::SIGTERM);
        Ok(())
    }

    fn controller_died(&mut self, s: ExitStatus) {
        self.controller_failed = true;
        self.controller_dead.push((mono_ns(), u64::MAX));
        if self.controller_joined {
            self.found
                .controller
                .push(format!("the controller {} during the run", describe(s)));
        }
        // What its wrapper started goes with it (it may hold the node, and
        // a restarted controller must be the only one).
        if self.external.is_some() {
            end_group(self.controller.id());
        }
        // Let iceoryx2 release the dead node's ports now, so that no
        // publisher waits on its full queues.
        let _ = services::remove_stale_nodes(&self.run_id);
    }

    fn restart_controller(&mut self) -> Result<()> {
        self.controller = spawn_controller(self.external.as_ref(), &self.pargs, &mut self.outputs)?;
        self.controller_pid
            .store(self.controller.id(), Ordering::Relaxed);
        self.sampled_pids.push(self.controller.id());
        self.node_pid_found = self.external.is_none();
        if let Some(d) = self.controller_dead.last_mut() {
            d.1 = mono_ns();
        }
        self.restarts += 1;
        self.found
            .notes
            .push(format!("the controller was restarted ({})", self.restarts));
        Ok(())
    }

    fn check_recorder(&mut self) -> Result<()> {
        if self.recorder_exit.is_some() {
            return Ok(());
        }
        if let Some(s) = self.recorder.try_wait()? {
            if !s.success() {
                self.found
                    .recording
                    .push(format!("recording stopped: the recorder {}", describe(s)));
                let _ = services::remove_stale_nodes(&self.run_id);
            }
            self.recorder_exit = Some(s);
        }
        Ok(())
    }

    /// How long the controller gets, once the plant ended, to end by itself
    /// before it is killed: [`CONTROLLER_EXIT_GRACE`], or
    /// [`ABSENT_CONTROLLER_EXIT_GRACE`] for a controller not in the loop at
    /// the end (held for lost by the plant's watchdog at the last step, or
    /// an external program that never opened its node): waiting for a hung,
    /// stopped or never-started controller would be in vain.
    fn controller_exit_grace(&self) -> Duration {
        let plant: Option<npd_nodes::plant::PlantSummary> =
            read_json(&RunDir::new(&self.args.out).summary(Process::Plant));
        let lost = plant.is_some_and(|p| p.controller_lost_at_end);
        let never_joined =
            !self.node_pid_found && services::node_pid(&self.run_id, "controller").is_none();
        if lost || never_joined {
            ABSENT_CONTROLLER_EXIT_GRACE
        } else {
            CONTROLLER_EXIT_GRACE
        }
    }

    /// After the plant ended: waits for the controller and the recorder,
    /// ends what is left of an external controller's group, removes the
    /// run's shared memory (unless someone else still uses it), rebuilds a
    /// dead recorder's log, and waits briefly for the controller's output.
    pub fn wind_down(&mut self, plant_status: ExitStatus) -> Result<Statuses> {
        let external = self.external.is_some();
        let controller_status = match self.controller_exit {
            Some(s) => s,
            None => {
                let grace = self.controller_exit_grace();
                let (status, killed) = wait_with_timeout(&mut self.controller, grace, external)?;
                if killed {
                    self.found.notes.push(format!(
                        "the controller did not end within {} s of the plant's end and was killed",
                        grace.as_secs_f64()
                    ));
                }
                status
            }
        };
        if external {
            // Before the run's files are removed: a process left of the
            // group (a wrapper's child) may still hold the controller's node.
            let left = end_group(self.controller.id());
            if left > 0 {
                self.found.notes.push(format!(
                    "{left} process(es) of the external controller's group outlived it and were ended"
                ));
            }
        }
        let recorder_status = self.recorder_status()?;
        self.release_run()?;
        // A recorder that died left a log without its end: rebuild it.
        self.found
            .recording
            .extend(crate::commands::recover::after_recorder_died(
                &self.args.out,
            ));
        self.drain_outputs();
        if let Some(e) = &self.external
            && !controller_status.success()
        {
            self.found.controller.push(format!(
                "the external controller {} (its output is in {})",
                describe(controller_status),
                e.log.display()
            ));
        }
        Ok([plant_status, controller_status, recorder_status])
    }

    fn recorder_status(&mut self) -> Result<ExitStatus> {
        if let Some(s) = self.recorder_exit {
            return Ok(s);
        }
        if self.stopped_at_start {
            self.stop_the_recorder_at_start()?;
        }
        let (s, _) = wait_with_timeout(&mut self.recorder, Duration::from_secs(10), false)?;
        if !s.success() {
            self.found
                .recording
                .push(format!("the recorder {}", describe(s)));
        }
        Ok(s)
    }

    /// Removes the run's shared-memory files, unless a viewer or a replay
    /// attached with `--run-id` still uses them.
    fn release_run(&mut self) -> Result<()> {
        let run_id = &self.run_id;
        let _ = services::remove_stale_nodes(run_id);
        match services::alive_nodes(run_id) {
            Ok(0) => services::remove_run_files(run_id)
                .context("removing the run's shared-memory files")?,
            Ok(n) => self.found.notes.push(format!(
                "{n} other process(es) still use run {run_id}; its shared memory is left to them"
            )),
            Err(e) => self
                .found
                .notes
                .push(format!("could not list the nodes of run {run_id}: {e}")),
        }
        Ok(())
    }

    /// The pipes close when the controller and any child of it exit; a
    /// child that keeps them open must not keep npd waiting.
    fn drain_outputs(&self) {
        let end = Instant::now() + Duration::from_secs(2);
        while self.outputs.iter().any(|o| !o.is_finished()) && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Clears what an earlier run left in the run directory: its files must
/// not pass for this run's.
pub fn clear_run_dir(out: &Path) {
    let dir = RunDir::new(out);
    for f in [
        dir.log(),
        dir.summary(Process::Plant),
        dir.summary(Process::Controller),
        dir.summary(Process::Recorder),
        dir.controller_log(),
        dir.unfinished_log(),
        dir.layout(),
        dir.peers_joined(),
    ] {
        let _ = std::fs::remove_file(f);
    }
    let _ = std::fs::remove_dir_all(dir.latency());
}
