//! The summary of `npd run` as text.

use npd_protocol::run_dir::RunDir;
use npd_report::report::latency_table;

use super::summary::RunSummary;

pub fn render(s: &RunSummary) -> String {
    let mut o = format!(
        "run {} ({} mode): {} of {} steps, {} deadline misses, {} torques rejected, {} steps recorded{}\n",
        s.run_id,
        s.mode,
        s.steps_run,
        s.steps_planned,
        s.deadline_misses,
        s.torques_rejected,
        s.recorded_steps,
        if s.recorder_gaps > 0 {
            format!(", {} MISSING from the log", s.recorder_gaps)
        } else {
            String::new()
        }
    );
    o += &format!(
        "log: {}   {:.0} steps/s   SCHED_FIFO plant/controller: {}/{}   peak RSS: {}\n",
        s.mcap.display(),
        s.steps_per_second,
        s.fifo[0],
        s.fifo[1],
        if s.peak_rss_bytes.is_empty() {
            "-".to_owned()
        } else {
            s.peak_rss_bytes
                .iter()
                .map(|(k, v)| format!("{k} {:.1} MB", *v as f64 / 1e6))
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    if let Some(dir) = s.mcap.parent() {
        o += &format!(
            "view it in Foxglove or Lichtblick (File → Open local file) with the layout {}\n",
            RunDir::new(dir).layout().display()
        );
    }
    o += "\n";
    if s.deadline_misses > 0 {
        let causes: Vec<String> = s
            .miss_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!("deadline misses by cause: {}\n", causes.join(", "));
    }
    if s.torques_rejected > 0 || s.duplicate_answers > 0 {
        let causes: Vec<String> = s
            .rejection_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!(
            "torques rejected by cause: {}; duplicate answers dropped: {}\n",
            if causes.is_empty() {
                "none".to_owned()
            } else {
                causes.join(", ")
            },
            s.duplicate_answers
        );
    }
    if s.late_wakeups > 0 {
        let causes: Vec<String> = s
            .wakeup_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!(
            "plant wake-ups later than the torque budget: {} ({})\n",
            s.late_wakeups,
            causes.join(", ")
        );
    }
    if let (Some(cmd), Some(status)) = (&s.controller_command, s.process_status[1]) {
        o += &format!(
            "external controller `{}`: exit status {status}\n",
            cmd.join(" ")
        );
    } else if let Some(cmd) = &s.controller_command {
        o += &format!(
            "external controller `{}`: killed by a signal\n",
            cmd.join(" ")
        );
    }
    for f in &s.faults {
        o += &format!("FAULT: {f}\n");
    }
    for n in &s.notes {
        o += &format!("{n}\n");
    }
    if !s.faults.is_empty() || !s.notes.is_empty() {
        o += "\n";
    }
    if s.recorded_steps == 0 {
        // No step: no metrics and no latency to show (they would be NaN).
        o += "no step was run and recorded: no metrics, no latencies\n";
        return o;
    }
    o += &s.metrics.table();
    o += "\n";
    o += &latency_table(&s.latency);
    o
}
