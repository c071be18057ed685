//! A URDF arm in the three-process loop: the Panda of configs/robots/
//! (7 joints, protocol v2) runs in lockstep and equals `npd sim` of the
//! same config bit for bit; its log carries its URDF and its joint names.

mod common;

use common::*;

#[test]
fn the_panda_in_lockstep_is_npd_sim_bit_for_bit() {
    for name in ["panda-pd.toml", "panda-npd.toml"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let config = config(name);
        let (code, summary, err) =
            npd_run(&config, &out, &["--mode", "lockstep", "--duration", "0.3"]);
        assert_eq!(code, 0, "{name}: {err}");
        assert_eq!(summary["steps_run"], 300, "{name}: {summary}");
        let (_, traj, cfg) = recorded(&out);
        assert_eq!(traj.steps.len(), 300, "{name}: every step recorded");
        assert_eq!(traj.steps[0].q.len(), 7, "{name}: seven joints");
        let chain = npd_model::config::robot_chain(&config).unwrap();
        let short = cfg.with_duration(0.3, "test").unwrap();
        let sim = npd_sim::simulate_arm(&short, chain).unwrap();
        assert_bitwise_equal(&traj, &sim);
        // The arm moved towards its target (not a comparison of two arms at rest).
        let last = traj.steps.last().unwrap();
        assert!(
            (0..7).all(|j| (last.q[j] - cfg.initial_q[j]).abs() > 0.05),
            "{name}: {:?}",
            last.q
        );
        check_viewer_topics(&out.join("run.mcap"));
    }
}

/// `/robot_description` is the Panda's URDF file, byte for byte (a CDR
/// string: 4 bytes of encapsulation, a u32 length with the NUL, the text),
/// and `/joint_states` names the chain's seven joints.
fn check_viewer_topics(log: &std::path::Path) {
    let bytes = std::fs::read(log).unwrap();
    let urdf = std::fs::read(root().join("configs/robots/panda.urdf")).unwrap();
    let (mut descriptions, mut joint_states) = (0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/robot_description" => {
                descriptions += 1;
                let len = u32::from_le_bytes(m.data[4..8].try_into().unwrap()) as usize;
                assert_eq!(len, urdf.len() + 1, "the URDF's length with its NUL");
                assert_eq!(&m.data[8..8 + urdf.len()], &urdf[..], "the URDF itself");
            }
            "/joint_states" => {
                joint_states += 1;
                let text = String::from_utf8_lossy(&m.data);
                for j in 1..=7 {
                    assert!(text.contains(&format!("panda_joint{j}")), "joint {j}");
                }
                assert!(!text.contains("finger"), "the held fingers are not joints");
            }
            _ => {}
        }
    }
    assert_eq!(descriptions, 1);
    assert!(joint_states >= 25, "{joint_states} /joint_states in 0.3 s");
}

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
