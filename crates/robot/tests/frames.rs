//! The frames a viewer's `/tf` gets (every joint of the URDF file, read
//! afresh) against the chain's forward kinematics (fixed joints folded):
//! two constructions of the same link poses.

use std::collections::HashMap;
use std::path::Path;

use npd_robot::spatial::Pose;
use npd_robot::{ChainSpec, UrdfFrames, urdf};

fn panda() -> (String, ChainSpec) {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/robots/panda.urdf"
    ));
    let spec = ChainSpec {
        fixed_joints: vec![
            ("panda_finger_joint1".into(), 0.02),
            ("panda_finger_joint2".into(), 0.03),
        ],
        ..ChainSpec::default()
    };
    (std::fs::read_to_string(path).unwrap(), spec)
}

/// Each link's pose in the base, composed from parent → child frames.
fn world_poses<'a>(
    frames: impl Iterator<Item = (&'a str, &'a str, Pose)>,
    base: &str,
) -> HashMap<String, Pose> {
    let edges: Vec<_> = frames.collect();
    let mut at = HashMap::from([(base.to_owned(), Pose::identity())]);
    while at.len() <= edges.len() {
        let before = at.len();
        for (parent, child, pose) in &edges {
            if let (Some(p), false) = (at.get(*parent).copied(), at.contains_key(*child)) {
                at.insert((*child).to_owned(), p.then(pose));
            }
        }
        assert!(at.len() > before, "every link reachable from the base");
    }
    at
}

#[test]
fn the_panda_frames_place_each_link_where_the_chain_does() {
    let (text, spec) = panda();
    let chain = urdf::chain_from_str(&text, &spec).unwrap();
    let frames = UrdfFrames::from_str(&text, &chain).unwrap();
    assert_eq!(frames.len(), 12, "every joint of the file, fixed ones too");
    for k in 0..20 {
        let q: Vec<f64> = (0..7)
            .map(|j| ((k * 7 + j) as f64 * 0.77).sin() * 2.0)
            .collect();
        let world = world_poses(frames.at(&q), &chain.base_link);
        for (j, pose) in chain.link_poses(&q).iter().enumerate() {
            let link = &chain.joints[j].link;
            let w = &world[link];
            assert!((w.rot - pose.rot).norm() < 1e-12, "{link} at {q:?}");
            assert!((w.pos - pose.pos).norm() < 1e-12, "{link} at {q:?}");
        }
        // The held fingers slide apart by 0.02 + 0.03 m along the hand's y.
        let (l, r) = (&world["panda_leftfinger"], &world["panda_rightfinger"]);
        let hand = &world["panda_hand"];
        let apart = hand.rot.transpose() * (l.pos - r.pos);
        assert!((apart.y - 0.05).abs() < 1e-12, "{apart}");
    }
}
