//! What the three actions of `npd replay` share: the note of a rebuilt or
//! unfinished log, bit-for-bit equality, and the external controller a log
//! names.

use npd_log::format::meta;
use npd_log::read::LogOverview;

/// Says on stderr that the log was rebuilt or is unfinished.
pub(super) fn note_recovery(log: &LogOverview) {
    if let Some(note) = crate::commands::recovery_note(log) {
        eprintln!("npd replay: note: {note}");
    }
}

/// True when `a` and `b` hold the same numbers, bit for bit.
pub(super) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The command line of the external controller that produced the log, if
/// one did (`npd run --controller-cmd` or `kind = "external"`).
pub(super) fn external_controller(log: &LogOverview) -> Option<&str> {
    log.metadata
        .get(meta::CONTROLLER_COMMAND)
        .map(String::as_str)
}
