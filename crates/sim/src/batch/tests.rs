//! The batched simulator against `npd sim`, lane by lane.

use super::*;
use crate::scalar::simulate;
use crate::scalar::tests::paper;
use rand::{Rng, SeedableRng};

/// Configs that differ in every per-lane quantity: law, gains, plant,
/// the controller's model, start and target; one diverges.
fn mixed(n: usize) -> Vec<Config> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    (0..n)
        .map(|i| {
            let mut c = paper(if i % 2 == 0 {
                "paper-npd.toml"
            } else {
                "paper-pd.toml"
            });
            // The tuned gains of the README, which settle on most of these.
            c.controller.law = if i % 2 == 0 {
                ControlLawConfig::Npd {
                    ap: [29.0, 33.6].into(),
                    bp: [191.4, 11.8].into(),
                    ad: [1.64, 0.167].into(),
                    epsilon: 0.001,
                }
            } else {
                ControlLawConfig::Pd {
                    kp: [436.0, 117.6].into(),
                    kd: [163.6, 30.5].into(),
                }
            };
            c = crate::perturbed(&c, 0.1, &mut rng);
            if let npd_model::config::ArmModel::Paper(a) = &mut c.controller.gravity_model {
                a.masses_kg[0] *= rng.gen_range(0.9..1.1);
            }
            c.initial_q = [rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5)].into();
            c.initial_dq = [rng.gen_range(-0.2..0.2), 0.0].into();
            c.target_q = [rng.gen_range(0.0..1.5), rng.gen_range(-1.0..1.5)].into();
            if i == 5 {
                c.controller.law = ControlLawConfig::Pd {
                    kp: [1e9, 1e9].into(),
                    kd: [1e9, 1e9].into(),
                };
                c.robot.torque_limits_nm = [1e300, 1e300].into();
            }
            c
        })
        .collect()
}

fn itae(cfg: &Config, t: &npd_model::Trajectory) -> f64 {
    t.steps
        .iter()
        .map(|s| {
            (0..JOINTS)
                .map(|j| s.t * (cfg.target_q[j] - s.q[j]).abs())
                .sum::<f64>()
        })
        .sum::<f64>()
        * cfg.loop_.period_s()
}

#[test]
fn the_streaming_scalar_outcome_equals_the_batched_one_bit_for_bit() {
    // `crate::outcome` (the tuner's path for a URDF arm) scores the steps as
    // they come; the batch scores its own lanes. Same configs, same bits.
    let cfgs = mixed(8);
    for (i, (c, b)) in cfgs.iter().zip(simulate_many::<Exact>(&cfgs)).enumerate() {
        match (crate::outcome(c, None), b) {
            (Ok(s), Ok(b)) => {
                assert_eq!(s.joints, b.joints, "lane {i}");
                assert_eq!(s.itae.to_bits(), b.itae.to_bits(), "lane {i}");
            }
            (Err(e), Err(f)) => assert_eq!(e, f, "lane {i}"),
            (s, b) => panic!("lane {i}: streaming {s:?}, batched {b:?}"),
        }
    }
}

#[test]
fn batched_metrics_equal_the_scalar_simulator_bit_for_bit() {
    let cfgs = mixed(11);
    let batched = simulate_many::<Exact>(&cfgs);
    assert_eq!(batched.len(), cfgs.len());
    let mut settled = 0;
    for (i, (c, b)) in cfgs.iter().zip(&batched).enumerate() {
        match (simulate(c), b) {
            (Ok(t), Ok(b)) => {
                assert_eq!(t.metrics(), b.joints, "lane {i}");
                assert_eq!(itae(c, &t).to_bits(), b.itae.to_bits(), "lane {i}");
                settled += b
                    .joints
                    .iter()
                    .filter(|m| m.settling_time_s.is_some())
                    .count();
            }
            (Err(e), Err(f)) => assert_eq!(e, *f, "lane {i}"),
            (s, b) => panic!("lane {i}: scalar {s:?}, batched {b:?}"),
        }
    }
    assert!(batched[5].is_err(), "the absurd gains diverge");
    assert!(
        settled > 5,
        "the comparison covers settled joints: {settled}"
    );
    // 8 lanes and 4 lanes, compiled for every instruction set this CPU
    // has, give the same.
    let eight: [Config; 8] = std::array::from_fn(|i| cfgs[i]);
    let four: [Config; 4] = std::array::from_fn(|i| cfgs[7 + i]);
    let mut isas = 0;
    for isa in Isa::ALL.into_iter().filter(|i| i.is_available()) {
        isas += 1;
        for (i, r) in simulate_lanes_on::<Exact, 8>(isa, &eight)
            .iter()
            .enumerate()
        {
            assert_eq!(r, &batched[i], "{isa:?}, lane {i} of 8");
        }
        for (i, r) in simulate_lanes_on::<Exact, 4>(isa, &four).iter().enumerate() {
            assert_eq!(r, &batched[7 + i], "{isa:?}, lane {i} of 4");
        }
    }
    eprintln!("bit for bit on {isas} instruction sets");
}

#[test]
fn chunks_of_any_size_give_each_configs_own_outcome() {
    let cfgs = mixed(8);
    let whole = simulate_many::<Exact>(&cfgs);
    for n in 1..=LANES {
        assert_eq!(
            simulate_chunk::<Exact>(&cfgs[..n]),
            whole[..n],
            "chunk of {n}"
        );
    }
    assert_eq!(simulate_many::<Exact>(&mixed(11)).len(), 11);
}

#[test]
fn fast_trigonometry_is_within_two_ulps_of_libm() {
    let mut worst = 0.0_f64;
    let xs: Vec<f64> = (0..20_001).map(|i| -50.0 + i as f64 * 0.005).collect();
    for chunk in xs.chunks(4) {
        let x: [f64; 4] = std::array::from_fn(|i| chunk[i.min(chunk.len() - 1)]);
        let (s, c) = Fast::sin_cos(&x);
        for i in 0..4 {
            // Error in units of 2^-52 relative to max(|f(x)|, 2^-10): libm
            // itself is correctly rounded to < 1 ulp.
            let ulp = |v: f64| v.abs().max(1.0 / 1024.0) * f64::EPSILON;
            worst = worst
                .max((s[i] - x[i].sin()).abs() / ulp(x[i].sin()))
                .max((c[i] - x[i].cos()).abs() / ulp(x[i].cos()));
        }
    }
    assert!(worst <= 2.0, "worst error {worst} ulp");
    assert!(Fast::cos(&[f64::NAN])[0].is_nan());
    assert_eq!(Fast::cos(&[1e7]), [1e7f64.cos()]);
}

#[test]
fn fast_cosine_of_the_sum_is_within_4e_16_of_libm() {
    // Over the angles the runs reach (|q| < 8 rad here, a diverging one
    // aside), on a grid that is not a multiple of π/4.
    let xs: Vec<f64> = (0..401).map(|i| -8.0 + i as f64 * 0.04 + 1e-3).collect();
    let mut worst = 0.0_f64;
    for &a in &xs {
        for b in xs.chunks(4) {
            let q1 = [a; 4];
            let q2: [f64; 4] = std::array::from_fn(|i| b[i.min(b.len() - 1)]);
            let [c1, s2, c2, c12] = Fast::arm(&q1, &q2);
            assert_eq!((c1, (s2, c2)), (Fast::cos(&q1), Fast::sin_cos(&q2)));
            for i in 0..4 {
                // libm's cos of the rounded sum, corrected to first order
                // for the rounding (two-sum), so the reference is cos of
                // the exact sum.
                let sum = q1[i] + q2[i];
                let b = sum - q1[i];
                let lost = (q1[i] - (sum - b)) + (q2[i] - b);
                let exact = sum.cos() - sum.sin() * lost;
                worst = worst.max((c12[i] - exact).abs());
            }
        }
    }
    assert!(worst <= 4e-16, "worst error {worst:e}");
    // Beyond the kernels' range, libm's.
    assert_eq!(Fast::arm(&[1e7], &[0.5]), Exact::arm(&[1e7], &[0.5]));
}

#[test]
fn fast_batched_metrics_agree_with_the_scalar_simulator_to_1e_9_on_every_isa_alike() {
    let cfgs = mixed(16);
    let scalar: Vec<_> = cfgs.iter().map(simulate).collect();
    let mut runs = vec![simulate_many::<Fast>(&cfgs)];
    for isa in Isa::ALL.into_iter().filter(|i| i.is_available()) {
        let (mut eight, mut four) = (Vec::new(), Vec::new());
        for batch in cfgs.chunks(8) {
            let lanes: [Config; 8] = std::array::from_fn(|i| batch[i]);
            eight.extend(simulate_lanes_on::<Fast, 8>(isa, &lanes));
        }
        for batch in cfgs.chunks(4) {
            let lanes: [Config; 4] = std::array::from_fn(|i| batch[i]);
            four.extend(simulate_lanes_on::<Fast, 4>(isa, &lanes));
        }
        runs.extend([eight, four]);
    }
    // No FMA and the same operations in every lane: lane count and
    // instruction set do not change a bit.
    for run in &runs {
        assert_eq!(run, &runs[0]);
    }
    let pairs = runs
        .iter()
        .flat_map(|run| scalar.iter().zip(run).enumerate());
    for (i, (s, b)) in pairs {
        match (s, b) {
            (Ok(t), Ok(b)) => {
                for (m, f) in t.metrics().iter().zip(&b.joints) {
                    assert_eq!(m.settling_time_s, f.settling_time_s, "lane {i}");
                    assert_eq!(m.rise_time_s, f.rise_time_s, "lane {i}");
                    assert_eq!(m.saturated_steps, f.saturated_steps, "lane {i}");
                    for (x, y) in [
                        (m.overshoot_pct, f.overshoot_pct),
                        (m.final_error_rad, f.final_error_rad),
                        (m.iae, f.iae),
                        (m.max_abs_torque_cmd_nm, f.max_abs_torque_cmd_nm),
                    ] {
                        assert!(
                            (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                            "lane {i}: {x} {y}"
                        );
                    }
                }
            }
            (Err(_), Err(_)) => {}
            (s, b) => panic!("lane {i}: scalar {:?}, batched {b:?}", s.as_ref().err()),
        }
    }
}
