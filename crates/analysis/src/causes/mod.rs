//! A cause for every deadline miss: the machine, the plant, the delivery of
//! the state, or the controller.
//!
//! The plant records each miss ([`MissRecord`]): when its state went out,
//! how late the plant itself woke for that step, and, if the controller's
//! answer came after all, what the answer's timestamps say
//! ([`LateAnswer`]). The launcher samples, every few milliseconds, each
//! CPU's hypervisor steal time and the processes' involuntary context
//! switches ([`MachineSample`]). [`classify`] gives each miss one
//! [`MissCause`], by the first rule that holds:
//!
//! 1. [`MissCause::Machine`]: the machine did not run us. Steal time on the
//!    plant's or the controller's CPU rose around the miss by enough to
//!    explain its episode (the consecutive misses it belongs to), or the
//!    plant's own clock jumped (it woke late by at least the torque budget)
//!    while the state also reached the controller late: both processes
//!    stopped together. Also (checked after rules 2-5): the controller took
//!    longer between receiving the state and publishing its answer than all
//!    the CPU time it used around the episode, so it was not run then (for a
//!    gap shorter than the steal counter's resolution: a longer one the
//!    counter would have shown, so the controller was blocked or stopped in
//!    its own code, rule 6), unless most samples around the episode (at
//!    least two) found it asleep in the kernel (`S` or `D`): then it slept
//!    or blocked in its own code, rule 6.
//! 2. [`MissCause::PlantLate`]: the plant itself woke late by at least the
//!    budget (it was catching up on a backlog), in a short episode that the
//!    controller ended by answering.
//! 3. [`MissCause::Preempted`]: the controller was switched out
//!    involuntarily around the miss of a short episode that it ended by
//!    answering again, or waited, runnable, for a CPU for half
//!    the episode (its scheduler run delay, which also grows while the
//!    hypervisor does not run its CPU).
//! 4. [`MissCause::StateLate`]: the answer shows the state reached the
//!    controller after the budget, or that the controller published its
//!    answer within the budget and the plant took it late, or that the
//!    state's delivery took longer than the controller's own part: a wake-up
//!    or the IPC was late, one way or the other.
//! 5. [`MissCause::ControllerCompute`]: the control law took at least half
//!    the budget.
//! 6. [`MissCause::ControllerLate`]: the controller had the state in time
//!    and computed fast, but its answer still came late (it published late).
//!
//! 3b. [`MissCause::ControllerWrongSeq`]: while the plant waited for this
//!    step's answer, torques came that answered nothing in need of an
//!    answer (duplicates of answers already given, seqs of states not yet
//!    published), or the late answer says the controller took this state
//!    after the next one was out (a period or more after its publication,
//!    or, in lockstep, after the next state's own publication, which comes
//!    as soon as the plant stops waiting): a controller that answers the
//!    newest state, as it must, would have answered that one (a stale seq).
//!
//! 3c. [`MissCause::ControllerLate`]: an answer to an earlier state came
//!    after this state's publication: the controller was still busy with
//!    that one when this one went out (a backlog of its own, not a late
//!    wake-up). The plant's clock says so, not the answer's claims.
//!
//! Rules 4-6 read the late answer's timestamps, rule 7 applies when there is
//! none. The episode's CPU time, run delay and involuntary switches come
//! from /proc/PID/schedstat and /proc/PID/status of the controller's
//! process.
//! 7. With no answer to that state: [`MissCause::ControllerLate`] if the
//!    controller ran for most of the episode (busy in its own code),
//!    [`MissCause::StateLate`] if the episode was short (at most
//!    [`SHORT_EPISODE_NS`]) and ended with the controller answering again
//!    (it was woken late and answered the newest state), else
//!    [`MissCause::ControllerSilent`] (dead, stopped or hung).
//!
//! A miss in an episode that another miss of the same episode shows to be
//! the machine's is the machine's too: a controller that was not run skips
//! the states that queued up meanwhile.
//!
//! Where it can be wrong: steal time is counted in ticks of 10 ms in
//! /proc/stat, so a stall shorter than a tick may go unseen (the miss is then
//! blamed on the controller), and a tick that happens to fall in an episode
//! is credited to the machine only when it is long enough to explain it.
//! Hypervisors that do not report steal leave only the "both clocks jumped"
//! rule. The controller's answer to a state it skipped never comes, so such
//! misses are classified by the rest of their episode. A controller that
//! blocks in its own code (a lock, a synchronous write) for less than
//! [`SHORT_EPISODE_NS`] and then answers looks like a late wake-up
//! ([`MissCause::StateLate`]) from outside.
//!
//! Timer wake-ups of the plant later than the torque budget get a cause too
//! ([`classify_wakeups`]): the machine (steal on the plant's CPU as long as
//! the lateness, within the counter's resolution), preemption (the plant
//! waited, runnable, for half the lateness, or was switched out), or the
//! timer (nothing sampled explains it).
//!
//! Pure: no clock, no I/O; the process shells gather the inputs.

pub use npd_model::records::{LateAnswer, LateWakeup, MissRecord};

mod evidence;
mod inputs;
mod misses;
#[cfg(test)]
mod tests;
mod wakeups;

pub use evidence::{Rise, evidence, windows};
pub use inputs::{MachineSample, SHORT_EPISODE_NS, Timing};
pub use misses::{Explained, MissCause, classify, count, dead_controller, explain, lockstep};
pub use wakeups::{WakeupCause, classify_wakeups, count_wakeups};
