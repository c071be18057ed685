//! The paper's two-link direct-drive arm (section 4) as a pure simulator.
//!
//! Dynamics of eq. (1) with the unmodelled friction and disturbance of
//! section 4, actuator saturation, and fixed-step RK4 under a zero-order hold
//! of the commanded torque. No IPC, no clock, no I/O, no allocation: the
//! plant process (`npd-nodes`) calls [`Plant::step`] once per control
//! period, and `npd sim` (`npd-sim`) does the same in one process.
//!
//! [`SerialPlant`] does the same for any serial arm (a URDF's), with the
//! dynamics of `npd-robot`; [`ArmPlant`] is either, as a config asks.
//!
//! Depends on `npd-model` and `npd-robot` only.
#![warn(missing_docs)]

pub mod arm_plant;
pub mod dynamics;
pub mod serial;

pub use arm_plant::{Applied, ArmPlant};
pub use dynamics::{Arm, Plant, PlantModel, StepOutcome};
pub use serial::{SerialModel, SerialPlant};
