//! `npd replay FILE.mcap --publish | --verify | --resim`: feed a log to other
//! processes, or prove that the recorded controller and plant still do what
//! they did.

use anyhow::Result;

mod args;
mod publish;
mod resim;
mod shared;
mod verify;

pub use args::{ReplayArgs, Topic};

/// Runs `npd replay`; returns the exit status.
pub fn run(args: &ReplayArgs) -> Result<u8> {
    if args.publish {
        publish::publish(args)
    } else if args.verify {
        match &args.controller {
            None => verify::verify(args),
            Some(other) => verify::compare_controller(args, other),
        }
    } else {
        resim::resim(args)
    }
}
