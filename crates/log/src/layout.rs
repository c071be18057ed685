//! The Foxglove and Lichtblick layout of a log, for an arm of any number of
//! joints: the 3D panel (the URDF of `/robot_description`, moved by `/tf`),
//! the `/rosout` lines, and plots of q against its target, e, τ_cmd against
//! the applied τ and its limit, k_p(e) (eq. 3), k_d(e) (eq. 4) and the
//! step's latencies, with one series per joint.
//!
//! The recorder writes [`layout`] for its arm into the run directory;
//! `docs/foxglove-layout.json` is the layout of the paper's two joints
//! (a test keeps it equal to `layout(2)`).
//!
//! Part of the format: depends on [`crate::format`] (topic names) only.

use serde_json::{Value, json};

use crate::format::{TOPIC_ROBOT_DESCRIPTION, TOPIC_ROSOUT, TOPIC_STEP};

/// One series of a Plot panel: `path` labelled `label`, on the log's time.
fn series(path: String, label: String) -> Value {
    json!({
        "value": path,
        "enabled": true,
        "timestampMethod": "receiveTime",
        "label": label,
    })
}

/// A Plot panel titled `title` with `paths`, each panel's title given in
/// the keys both apps read.
fn plot(title: &str, paths: Vec<Value>) -> Value {
    json!({
        "title": title,
        "paths": paths,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "showLegend": true,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "isSynced": true,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
        "foxglovePanelTitle": title,
        "lichtblickPanelTitle": title,
    })
}

/// For each joint j (labelled from 1, as in the paper), the series of
/// `fields`: (field of `topic`, label before the joint's number, label
/// after it).
fn per_joint(joints: usize, topic: &str, fields: &[(&str, &str, &str)]) -> Vec<Value> {
    (0..joints)
        .flat_map(|j| {
            fields.iter().map(move |(field, before, after)| {
                series(
                    format!("{topic}.{field}[{j}]"),
                    format!("{before}{}{after}", j + 1),
                )
            })
        })
        .collect()
}

/// The 3D panel: the arm from `/robot_description` on a grid in `world`.
fn three_d() -> Value {
    json!({
        "cameraState": {
            "perspective": true, "distance": 4.5, "phi": 80, "thetaOffset": 0,
            "target": [0, 0, 0], "targetOffset": [0.6, 0, 0.3],
            "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01, "far": 100,
        },
        "followMode": "follow-none",
        "followTf": "world",
        "scene": { "transforms": { "showLabel": false } },
        "transforms": {},
        "topics": { TOPIC_ROBOT_DESCRIPTION: { "visible": true } },
        "layers": { "grid": {
            "visible": true, "frameId": "world", "layerId": "foxglove.Grid", "size": 4,
            "divisions": 8, "position": [0, 0, 0], "rotation": [90, 0, 0],
        } },
    })
}

/// The layout of a log of an arm with `joints` joints.
pub fn layout(joints: usize) -> Value {
    let q = per_joint(
        joints,
        TOPIC_STEP,
        &[("q", "q", ""), ("q_target", "q", " target")],
    );
    let e = per_joint(joints, TOPIC_STEP, &[("e", "e", "")]);
    let tau = per_joint(
        joints,
        TOPIC_STEP,
        &[
            ("tau_cmd", "tau_cmd", ""),
            ("tau", "tau", " applied"),
            ("tau_max", "tau_max", ""),
        ],
    );
    let kp = per_joint(joints, TOPIC_STEP, &[("kp", "kp", "")]);
    let kd = per_joint(joints, TOPIC_STEP, &[("kd", "kd", "")]);
    let latency = [
        ("round_trip_ns", "round trip"),
        ("wake_late_ns", "wake-up lateness"),
        ("compute_ns", "controller compute"),
    ]
    .map(|(field, label)| series(format!("{TOPIC_STEP}.{field}"), label.into()))
    .to_vec();
    json!({
        "configById": {
            "3D!arm": three_d(),
            "Plot!q": plot("q against the target [rad]", q),
            "Plot!e": plot("position error e [rad]", e),
            "Plot!tau": plot("tau_cmd against tau, with the limits [N m]", tau),
            "Plot!kp": plot("k_p(e), eq. (3)", kp),
            "Plot!kd": plot("k_d(e), eq. (4)", kd),
            "Plot!latency": plot("per-step latency [ns]", latency),
            "RosOut!log": { "searchTerms": [], "minLogLevel": 1, "topicToRender": TOPIC_ROSOUT },
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1 },
        "layout": {
            "direction": "row", "splitPercentage": 40,
            "first": { "direction": "column", "splitPercentage": 65, "first": "3D!arm", "second": "RosOut!log" },
            "second": { "direction": "column", "splitPercentage": 50,
                "first": { "direction": "row", "splitPercentage": 50,
                    "first": { "direction": "column", "first": "Plot!q", "second": "Plot!e" },
                    "second": { "direction": "column", "first": "Plot!tau", "second": "Plot!latency" } },
                "second": { "direction": "row", "first": "Plot!kp", "second": "Plot!kd" } },
        },
    })
}

/// [`layout`] as the file the recorder writes: pretty JSON and a newline.
pub fn layout_file(joints: usize) -> String {
    let mut text = serde_json::to_string_pretty(&layout(joints)).expect("JSON values serialise");
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/foxglove-layout.json, the layout the README and the viewer
    /// check import, is this module's layout of the paper's two joints;
    /// its panels, titles and series were written by hand before this
    /// module, and were checked to be the same when it took them over.
    #[test]
    fn the_documented_layout_is_the_paper_arms() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../docs/foxglove-layout.json"
        );
        let doc = std::fs::read_to_string(path).unwrap();
        let parsed: Value = serde_json::from_str(&doc).unwrap();
        assert!(parsed == layout(2), "{path} is not layout(2)");
        assert!(
            doc == layout_file(2),
            "regenerate {path} from npd_log::layout"
        );
    }

    /// Seven joints give seven of each per-joint series, indexed 0..7 and
    /// labelled 1..7, in joint order.
    #[test]
    fn every_joint_has_its_series() {
        let l = layout(7);
        let paths = |panel: &str| -> Vec<(String, String)> {
            l["configById"][panel]["paths"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| {
                    (
                        s["value"].as_str().unwrap().into(),
                        s["label"].as_str().unwrap().into(),
                    )
                })
                .collect()
        };
        let q = paths("Plot!q");
        assert_eq!(q.len(), 14);
        assert_eq!(q[12], ("/npd/step.q[6]".into(), "q7".into()));
        assert_eq!(q[13], ("/npd/step.q_target[6]".into(), "q7 target".into()));
        let tau = paths("Plot!tau");
        assert_eq!(tau.len(), 21);
        assert_eq!(tau[19], ("/npd/step.tau[6]".into(), "tau7 applied".into()));
        for panel in ["Plot!e", "Plot!kp", "Plot!kd"] {
            let p = paths(panel);
            assert_eq!(p.len(), 7, "{panel}");
            assert!(p[6].0.ends_with("[6]"), "{panel}: {:?}", p[6]);
        }
        assert_eq!(paths("Plot!latency").len(), 3);
    }
}
