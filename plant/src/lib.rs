//! The paper's two-link direct-drive arm (section 4) as a pure simulator.
//!
//! The pure core is [`dynamics`]; [`process`] is the thin shell that runs it
//! as the plant process over iceoryx2.
//!
//! Dynamics of eq. (1) with the unmodelled friction and disturbance of
//! section 4, actuator saturation, and fixed-step RK4 under a zero-order hold
//! of the commanded torque. No IPC, no clock, no I/O, no allocation: the
//! plant process calls [`Plant::step`] once per control period.
#![warn(missing_docs)]

pub mod dynamics;

pub use dynamics::{Arm, Plant, PlantModel, StepOutcome};

pub mod process;
