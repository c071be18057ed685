//! The unit cube of the search and the gains it maps to.

use super::*;

#[test]
fn a_point_of_the_cube_gives_back_the_gains_it_came_from() {
    let npd = ControlLawConfig::Npd {
        ap: JointVec::new([300.0, 300.0, 200.0, 40.0, 40.0, 20.0]),
        bp: JointVec::new([600.0, 600.0, 400.0, 80.0, 80.0, 20.0]),
        ad: JointVec::new([2.0, 2.0, 1.25, 0.4, 0.25, 0.05]),
        epsilon: 0.05,
    };
    let x = Law::Npd.point(&npd).unwrap();
    assert_eq!(x.len(), Law::Npd.dimensions(6));
    // x[p · n + j]: a_p of joint 3 is 200 on a log scale from 10^0 to 10^4.
    assert!((x[2] - 200f64.log10() / 4.0).abs() < 1e-15, "{x:?}");
    let ControlLawConfig::Npd { ap, bp, ad, .. } = Law::Npd.gains(&x, 0.05, 6) else {
        panic!("NPD gains")
    };
    let ControlLawConfig::Npd {
        ap: a0,
        bp: b0,
        ad: d0,
        ..
    } = npd
    else {
        unreachable!()
    };
    for (got, want) in [(ap, a0), (bp, b0), (ad, d0)] {
        for j in 0..6 {
            assert!((got[j] / want[j] - 1.0).abs() < 1e-12, "{got:?} {want:?}");
        }
    }
    // Another law has no point; gains outside the ranges are clamped.
    assert!(Law::Pd.point(&npd).is_none());
    let pd = ControlLawConfig::Pd {
        kp: JointVec::new([1e9, 1.0]),
        kd: JointVec::new([1e-9, 10.0]),
    };
    assert_eq!(Law::Pd.point(&pd).unwrap(), vec![1.0, 0.0, 0.0, 0.4]);
    // The twins have the same k_p and k_d at e = 0 (eq. 3 and 4 at e = 0).
    let ControlLawConfig::Pd { kp, kd } = Law::Pd.twin(&npd, 0.001) else {
        panic!("a PD twin")
    };
    assert_eq!((kp[2], kd[2]), (200.0, 1.25 / 0.05));
    let back = Law::Npd.twin(&pd, 0.01);
    assert_eq!(
        back,
        ControlLawConfig::Npd {
            ap: JointVec::new([1e9, 1.0]),
            bp: JointVec::new([1.0, 1.0]),
            ad: JointVec::new([1e-9 * 0.01, 10.0 * 0.01]),
            epsilon: 0.01,
        }
    );
    assert_eq!(Law::Npd.twin(&npd, 0.001), npd);
}

/// The search spends at most its budget: the crate's limit stops a run
/// only after the generation that reaches it (a budget of 20 spent 27).
#[test]
fn the_search_never_spends_more_than_its_budget() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper-npd.toml");
    let cfg = Config::load(&path)
        .unwrap()
        .with_duration(0.5, "test")
        .unwrap();
    for (law, budget) in [(Law::Npd, 20), (Law::Pd, 30), (Law::Npd, 45)] {
        let settings = TuneSettings {
            law,
            objective: Objective::Settling,
            constraints: Constraints {
                max_overshoot_pct: 0.5,
            },
            budget,
            seed: 3,
        };
        let spent = std::sync::atomic::AtomicUsize::new(0);
        let count = || {
            spent.fetch_add(1, Ordering::Relaxed);
        };
        let reported = match tune(&cfg, None, &settings, &count) {
            Ok(t) => t.evaluations as usize,
            Err(TuneError::Infeasible { evaluations, .. }) => evaluations,
            Err(e) => panic!("{e}"),
        };
        let spent = spent.load(Ordering::Relaxed);
        assert_eq!(reported, spent, "{law:?} {budget}");
        assert!(
            spent <= budget,
            "{law:?}: {spent} evaluations for a budget of {budget}"
        );
    }
}
