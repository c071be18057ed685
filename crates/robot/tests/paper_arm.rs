//! The chain's RNEA, CRBA and ABA on the paper's arm against the closed
//! forms of section 4 (npd_model::Arm, which the paper prints), and the
//! shipped `configs/robots/paper-2link.urdf` against the built-in chain.

use nalgebra::{Vector2, Vector3};
use npd_model::Arm;
use npd_robot::{Chain, ChainSpec, Workspace, urdf};
use proptest::prelude::*;

fn paper() -> (Chain, Arm) {
    (
        Chain::planar_two_link([10.0, 3.0], [1.1, 0.8], 9.8),
        Arm::paper(),
    )
}

/// |a − b| ≤ 1e-12 relative to the larger magnitude (or 1e-12 absolute).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

proptest! {
    #[test]
    fn m_g_and_c_equal_section_4(q1 in -3.2f64..3.2, q2 in -3.2f64..3.2, v1 in -5.0f64..5.0, v2 in -5.0f64..5.0) {
        let (chain, arm) = paper();
        let mut w = Workspace::new(&chain);
        let (q, dq) = (Vector2::new(q1, q2), Vector2::new(v1, v2));
        let g = chain.gravity_torques(&mut w, &[q1, q2]).to_vec();
        let want = arm.gravity(&q);
        prop_assert!(close(g[0], want[0]) && close(g[1], want[1]), "G {g:?} vs {want:?}");
        let c = chain.coriolis_torques(&mut w, &[q1, q2], &[v1, v2]).to_vec();
        let want = arm.coriolis(&q, &dq);
        prop_assert!(close(c[0], want[0]) && close(c[1], want[1]), "C q̇ {c:?} vs {want:?}");
        let m = chain.mass_matrix(&mut w, &[q1, q2]).clone();
        let want = arm.mass_matrix(&q);
        for (i, k) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            prop_assert!(close(m[(i, k)], want[(i, k)]), "M {m} vs {want}");
        }
    }

    #[test]
    fn aba_solves_eq_1(q1 in -3.2f64..3.2, q2 in -3.2f64..3.2, v1 in -5.0f64..5.0, v2 in -5.0f64..5.0,
                       t1 in -300.0f64..300.0, t2 in -100.0f64..100.0) {
        let (chain, arm) = paper();
        let mut w = Workspace::new(&chain);
        let (q, dq) = (Vector2::new(q1, q2), Vector2::new(v1, v2));
        let ddq = chain.forward_dynamics(&mut w, &[q1, q2], &[v1, v2], &[t1, t2]).to_vec();
        // Section 4's M q̈ = τ − C − G solved directly.
        let rhs = Vector2::new(t1, t2) - arm.coriolis(&q, &dq) - arm.gravity(&q);
        let want = arm.mass_matrix(&q).lu().solve(&rhs).unwrap();
        for i in 0..2 {
            prop_assert!((ddq[i] - want[i]).abs() <= 1e-10 * want.amax().max(1.0), "q̈ {ddq:?} vs {want}");
        }
    }
}

#[test]
fn the_shipped_urdf_is_the_built_in_chain() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs/robots/paper-2link.urdf");
    let spec = ChainSpec {
        gravity_mps2: 9.8,
        ..ChainSpec::default()
    };
    let from_file = urdf::read_file(&path, &spec).unwrap();
    let (built_in, _) = paper();
    assert_eq!(from_file.dof(), 2);
    assert_eq!(from_file.joint_names(), ["joint1", "joint2"]);
    for (a, b) in from_file.joints.iter().zip(&built_in.joints) {
        assert_eq!(a.origin(), b.origin());
        assert_eq!(a.axis(), b.axis());
        assert_eq!(a.body.mass, b.body.mass);
        assert_eq!(a.body.com, b.body.com);
        assert_eq!(a.body.rot, b.body.rot);
    }
    assert_eq!(from_file.gravity, Vector3::new(0.0, 0.0, -9.8));
    // The limits and friction of configs/paper-*.toml.
    let l: Vec<_> = from_file
        .joints
        .iter()
        .map(|j| (j.limits.effort, j.limits.damping, j.limits.friction))
        .collect();
    assert_eq!(l, [(600.0, 3.0, 0.5), (200.0, 2.0, 0.5)]);
}
