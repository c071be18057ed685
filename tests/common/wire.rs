//! The real `#[repr(C)]` layouts of the wire types, for the tests that
//! compare documents and other languages with them.

use std::collections::BTreeMap;
use std::mem::{offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use npd_protocol::wire::{Event, JointState, StepReport, Torque};

/// (field, offset, size) of every field, in declaration order.
pub type Layout = Vec<(&'static str, usize, usize)>;

macro_rules! layout {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let v: $t = Default::default();
        vec![$((stringify!($f), offset_of!($t, $f), std::mem::size_of_val(&v.$f))),*]
    }};
}

pub fn real_layouts() -> BTreeMap<&'static str, (usize, Layout)> {
    // SAFETY: type_name only returns the name given in #[type_name].
    let name = |f: unsafe fn() -> &'static str| unsafe { f() };
    BTreeMap::from([
        (
            name(<JointState as ZeroCopySend>::type_name),
            (
                size_of::<JointState>(),
                layout!(JointState {
                    seq,
                    t,
                    q,
                    dq,
                    publish_mono_ns,
                    publish_wall_ns,
                    flags,
                    dof
                }),
            ),
        ),
        (
            name(<Torque as ZeroCopySend>::type_name),
            (
                size_of::<Torque>(),
                layout!(Torque {
                    seq,
                    dof,
                    _pad,
                    tau_cmd,
                    kp,
                    kd,
                    e,
                    state_received_mono_ns,
                    publish_mono_ns,
                    compute_ns,
                    skipped_states
                }),
            ),
        ),
        (
            name(<StepReport as ZeroCopySend>::type_name),
            (
                size_of::<StepReport>(),
                layout!(StepReport {
                    seq,
                    tau_cmd,
                    tau,
                    command_seq,
                    wake_late_ns,
                    round_trip_ns,
                    physics_ns,
                    compute_ns,
                    state_latency_ns,
                    misses_total,
                    step_wall_ns,
                    flags,
                    dof
                }),
            ),
        ),
        (
            name(<Event as ZeroCopySend>::type_name),
            (
                size_of::<Event>(),
                layout!(Event {
                    kind,
                    source,
                    seq,
                    wall_ns,
                    a,
                    b
                }),
            ),
        ),
    ])
}
