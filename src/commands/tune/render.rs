//! What `npd tune` prints: the gains and per-joint tables, the robustness
//! lines and the verdict.

use std::path::Path;

use npd_analysis::tune::{Robustness, later_settling};
use npd_report::report::opt_s;

use super::report::{Row, TuneReport, gains_text};

pub(super) fn verdict(rows: &[Row], robust: bool) -> String {
    if robust {
        return robust_verdict(rows);
    }
    let tuned = |c: &str| {
        rows.iter()
            .find(|r| r.controller == c && r.gains_from == "tuned")
    };
    match (
        tuned("npd").and_then(|r| later_settling(&r.evaluation.joints)),
        tuned("pd").and_then(|r| later_settling(&r.evaluation.joints)),
    ) {
        (Some(n), Some(p)) => {
            let dof = tuned("npd").map_or(2, |r| r.evaluation.joints.len());
            let joints = if dof == 2 {
                "both joints".to_owned()
            } else {
                format!("all {dof} joints")
            };
            let (fast, slow, a, b) = if n <= p {
                ("NPD", "PD", n, p)
            } else {
                ("PD", "NPD", p, n)
            };
            format!(
                "each tuned under the same constraints, {fast} settles {joints} in {a:.3} s and {slow} in {b:.3} s: {fast} is faster by {:.0} %",
                100.0 * (b - a) / b
            )
        }
        _ => "one of the tuned controllers does not settle within the run".into(),
    }
}

fn robust_verdict(rows: &[Row]) -> String {
    let out = |c: &str| {
        rows.iter()
            .find(|r| r.controller == c && r.gains_from == "robust")
            .and_then(|r| r.out_of_sample.as_ref())
    };
    let (Some(n), Some(p)) = (out("npd"), out("pd")) else {
        return "no robust rows".into();
    };
    let one = |name: &str, b: &Robustness| {
        let settles = match (b.settling_both_median_s, b.settling_both_p90_s) {
            (Some(m), p90) => format!(
                "settles both joints in a median {} s (p90 {})",
                opt_s(Some(m)),
                p90.map_or("not settled".into(), |p| format!("{} s", opt_s(Some(p))))
            ),
            (None, _) => "does not settle both joints on half of the plants or more".into(),
        };
        format!(
            "{name} {settles}, does not settle on {} and violates a constraint on {}",
            b.unsettled_plants, b.violating_plants
        )
    };
    format!(
        "robust-tuned, on {} fresh plants (±{} %, out of sample): {}; {}",
        n.samples,
        n.uncertainty_pct,
        one("NPD", n),
        one("PD", p)
    )
}

/// `xs` formatted by `f`, joined by " / ".
fn joined(xs: &[f64], f: impl Fn(f64) -> String) -> String {
    xs.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" / ")
}

fn robustness_line(name: &str, from: &str, b: &Robustness) -> String {
    format!(
        "{:<5}{:<9} ±{}% x {}: all joints settled median {} / p90 {} / worst {} s; unsettled plants {}, violating {}; per joint: settling median {} / worst {} s, not settled {:?}; overshoot worst {} %; |final error| worst {} rad; diverged {}\n",
        name,
        from,
        b.uncertainty_pct,
        b.samples,
        opt_s(b.settling_both_median_s),
        opt_s(b.settling_both_p90_s),
        opt_s(b.settling_both_worst_s),
        b.unsettled_plants,
        b.violating_plants,
        b.settling_median_s
            .iter()
            .map(|s| opt_s(*s))
            .collect::<Vec<_>>()
            .join(", "),
        b.settling_worst_s
            .iter()
            .map(|s| opt_s(*s))
            .collect::<Vec<_>>()
            .join(", "),
        b.not_settled,
        joined(&b.overshoot_worst_pct, |x| format!("{x:.2}")),
        joined(&b.final_error_worst_rad, |x| format!("{x:.1e}")),
        b.diverged
    )
}

pub(super) fn render(r: &TuneReport, out: &Path) -> String {
    let mut o = format!(
        "npd tune: objective {}, overshoot <= {} %, no saturation; {:.0} simulations/s\n\n",
        r.objective, r.max_overshoot_pct, r.candidates_per_second
    );
    o += &gains_table(&r.rows);
    if r.rows.iter().any(|x| x.robustness.is_some()) {
        o += &match r.robust {
            Some(x) => format!(
                "\nin sample: the {} plants tuned on (seeds {}..), controller keeps its nominal model:\n",
                x.samples, x.seed
            ),
            None => {
                "\nrobustness over perturbed plants (controller keeps its nominal model):\n".into()
            }
        };
        for row in &r.rows {
            if let Some(b) = &row.robustness {
                o += &robustness_line(&row.controller.to_uppercase(), row.gains_from, b);
            }
        }
    }
    if let Some(x) = r.robust {
        o += &format!(
            "\nout of sample: {} fresh plants (seeds {}..):\n",
            x.test_samples, x.test_seed
        );
        for row in &r.rows {
            if let Some(b) = &row.out_of_sample {
                o += &robustness_line(&row.controller.to_uppercase(), row.gains_from, b);
            }
        }
    }
    if let Some(v) = &r.verdict {
        o += &format!("\nverdict: {v}\n");
    }
    o += &format!(
        "\nwrote {} (ready for `npd sim` and `npd run`){}\n",
        r.tuned_configs
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        if r.verdict.is_some() {
            format!(" and {}/tuned-position.png", out.display())
        } else {
            String::new()
        }
    );
    o
}

/// Each row's gains and its figures on the nominal plant: one line per row
/// for the paper's two joints, one line per joint under each row's gains
/// for a longer arm.
fn gains_table(rows: &[Row]) -> String {
    if rows.iter().any(|r| r.evaluation.joints.len() > 2) {
        return rows.iter().map(joint_table).collect();
    }
    let mut o = String::new();
    o += &format!(
        "{:<5}{:<9}{:<54}{:>26}{:>16}{:>22}{:>22}{:>12}\n",
        "",
        "gains",
        "",
        "settling [s]",
        "overshoot [%]",
        "|final error| [rad]",
        "max |tau_cmd| [N m]",
        "saturated"
    );
    for row in rows {
        let e = &row.evaluation;
        let j =
            |f: &dyn Fn(usize) -> String| (0..e.joints.len()).map(f).collect::<Vec<_>>().join(", ");
        o += &format!(
            "{:<5}{:<9}{:<54}{:>26}{:>16}{:>22}{:>22}{:>12}{}\n",
            row.controller.to_uppercase(),
            row.gains_from,
            gains_text(&e.gains),
            j(&|i| opt_s(e.joints[i].settling_time_s)),
            j(&|i| format!("{:.2}", e.joints[i].overshoot_pct)),
            j(&|i| format!("{:.1e}", e.joints[i].final_error_rad.abs())),
            j(&|i| format!("{:.0}", e.joints[i].max_abs_torque_cmd_nm)),
            j(&|i| e.joints[i].saturated_steps.to_string()),
            if e.feasible {
                String::new()
            } else {
                format!("  infeasible: {}", e.violations.join(", "))
            }
        );
    }
    o
}

/// One row's gains, then its figures joint by joint.
fn joint_table(row: &Row) -> String {
    let e = &row.evaluation;
    let mut o = format!(
        "{:<5}{:<9}{}{}\n",
        row.controller.to_uppercase(),
        row.gains_from,
        gains_text(&e.gains),
        if e.feasible {
            String::new()
        } else {
            format!("\n     infeasible: {}", e.violations.join(", "))
        }
    );
    o += &format!(
        "     {:>5}{:>14}{:>15}{:>21}{:>21}{:>11}\n",
        "joint",
        "settling [s]",
        "overshoot [%]",
        "|final error| [rad]",
        "max |tau_cmd| [N m]",
        "saturated"
    );
    for (j, m) in e.joints.iter().enumerate() {
        o += &format!(
            "     {:>5}{:>14}{:>15.2}{:>21.1e}{:>21.0}{:>11}\n",
            j + 1,
            opt_s(m.settling_time_s),
            m.overshoot_pct,
            m.final_error_rad.abs(),
            m.max_abs_torque_cmd_nm,
            m.saturated_steps
        );
    }
    o + "\n"
}
