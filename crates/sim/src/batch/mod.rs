//! Batched closed-loop simulation: many experiments (candidates × plants ×
//! tasks) stepped together, scored on the fly.
//!
//! [`crate::scalar::simulate`] runs one experiment with nalgebra types and
//! keeps every step; tuning and campaigns run hundreds of thousands of
//! experiments and only need their metrics. Here `N` experiments share one
//! loop in structure-of-arrays form (`[f64; N]` per quantity, one lane per
//! experiment), so the arithmetic of the controller, eq. (6) or eqs. (9)-(10),
//! and of eq. (1) with RK4 runs lane-wise in plain arrays the compiler
//! vectorises, and the metrics of section 5 are accumulated step by step
//! instead of from a stored trajectory.
//!
//! Every floating-point operation is the one the scalar path does, in the
//! same order (products are precomputed only where the scalar code
//! associates them the same way), and the trigonometric functions are the
//! same `f64::cos`/`f64::sin`, so each lane's metrics equal those of
//! `npd sim` bit for bit (tested). Pure computation: no I/O, no clock, and
//! no allocation inside the loop.

use npd_model::config::{ArmModel, ControlLawConfig};
use npd_model::metrics::{JointMetrics, SETTLING_BAND};
use npd_model::{Config, JOINTS};

pub use crate::scalar::Outcome;
use crate::scalar::SimError;

/// Lanes per batch used by [`simulate_many`] and [`simulate_chunk`]: one
/// AVX-512 vector, or two AVX2 vectors, per quantity. Measured on this VM
/// (`benches/batch.rs`, `Fast`, periods per CPU second): 8 lanes 4.4 M with
/// AVX-512, 3.9 M with AVX2; 4 lanes 3.4 M with AVX2. A chunk of four or
/// fewer runs as a 4-lane batch, so small sets are not padded to eight.
pub const LANES: usize = 8;

/// Per-lane constants of the plant, the controller and the task.
#[derive(Clone, Copy)]
struct Params<const N: usize> {
    // Plant: products of the masses and lengths, associated as dynamics.rs does.
    m1l1l1: [f64; N],
    l1l1_l2l2: [f64; N],
    two_l1l2: [f64; N],
    m2: [f64; N],
    m2l2l2: [f64; N],
    m2l1l2: [f64; N],
    m2l2g: [f64; N],
    m12l1g: [f64; N],
    visc: [[f64; N]; JOINTS],
    coul: [[f64; N]; JOINTS],
    dist: [[f64; N]; JOINTS],
    limit: [[f64; N]; JOINTS],
    // Controller's gravity model.
    c_m2l2g: [f64; N],
    c_m12l1g: [f64; N],
    // Gains in one form for both laws: k_p = a + b e², k_d = d / (ε + c e²);
    // PD is b = 0, c = 0, ε = 1, which gives k_p and k_d exactly.
    a: [[f64; N]; JOINTS],
    b: [[f64; N]; JOINTS],
    d: [[f64; N]; JOINTS],
    c: [f64; N],
    eps: [f64; N],
    target: [[f64; N]; JOINTS],
}

impl<const N: usize> Params<N> {
    fn new(cfgs: &[Config; N]) -> Self {
        let lane =
            |f: &dyn Fn(&Config) -> f64| -> [f64; N] { std::array::from_fn(|i| f(&cfgs[i])) };
        let joint = |f: &dyn Fn(&Config, usize) -> f64| -> [[f64; N]; JOINTS] {
            std::array::from_fn(|j| std::array::from_fn(|i| f(&cfgs[i], j)))
        };
        // The batched simulator is section 4's closed form; its callers
        // (npd tune, npd campaign) refuse a URDF arm before they get here.
        let paper = |m: &ArmModel| *m.paper().expect("the paper's arm");
        let arm = |c: &Config| paper(&c.robot.arm);
        let gains = |c: &Config, j: usize| match c.controller.law {
            ControlLawConfig::Npd { ap, bp, ad, .. } => (ap[j], bp[j], ad[j]),
            ControlLawConfig::Pd { kp, kd } => (kp[j], 0.0, kd[j]),
            // The callers (npd tune, npd campaign) refuse external
            // controllers; here one would be gravity compensation alone.
            ControlLawConfig::External => (0.0, 0.0, 0.0),
        };
        Params {
            m1l1l1: lane(&|c| arm(c).masses_kg[0] * arm(c).lengths_m[0] * arm(c).lengths_m[0]),
            l1l1_l2l2: lane(&|c| {
                let l = arm(c).lengths_m;
                l[0] * l[0] + l[1] * l[1]
            }),
            two_l1l2: lane(&|c| 2.0 * arm(c).lengths_m[0] * arm(c).lengths_m[1]),
            m2: lane(&|c| arm(c).masses_kg[1]),
            m2l2l2: lane(&|c| arm(c).masses_kg[1] * arm(c).lengths_m[1] * arm(c).lengths_m[1]),
            m2l1l2: lane(&|c| arm(c).masses_kg[1] * arm(c).lengths_m[0] * arm(c).lengths_m[1]),
            m2l2g: lane(&|c| arm(c).masses_kg[1] * arm(c).lengths_m[1] * arm(c).gravity_mps2),
            m12l1g: lane(&|c| {
                let a = arm(c);
                (a.masses_kg[0] + a.masses_kg[1]) * a.lengths_m[0] * a.gravity_mps2
            }),
            visc: joint(&|c, j| c.robot.viscous_friction[j]),
            coul: joint(&|c, j| c.robot.coulomb_friction_nm[j]),
            dist: joint(&|c, j| c.robot.disturbance_amplitude_nm[j]),
            limit: joint(&|c, j| c.robot.torque_limits_nm[j]),
            c_m2l2g: lane(&|c| {
                let a = paper(&c.controller.gravity_model);
                a.masses_kg[1] * a.lengths_m[1] * a.gravity_mps2
            }),
            c_m12l1g: lane(&|c| {
                let a = paper(&c.controller.gravity_model);
                (a.masses_kg[0] + a.masses_kg[1]) * a.lengths_m[0] * a.gravity_mps2
            }),
            a: joint(&|c, j| gains(c, j).0),
            b: joint(&|c, j| gains(c, j).1),
            d: joint(&|c, j| gains(c, j).2),
            c: lane(&|c| match c.controller.law {
                ControlLawConfig::Npd { .. } => 1.0,
                ControlLawConfig::Pd { .. } | ControlLawConfig::External => 0.0,
            }),
            eps: lane(&|c| match c.controller.law {
                ControlLawConfig::Npd { epsilon, .. } => epsilon,
                ControlLawConfig::Pd { .. } | ControlLawConfig::External => 1.0,
            }),
            target: joint(&|c, j| c.target_q[j]),
        }
    }
}

mod trig;

pub use trig::{Exact, Fast, Trig};

/// sign(x) with sign(0) = 0, as `npd_plant::dynamics::sign`.
#[inline(always)]
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// q̈ of eq. (1) for every lane, as `PlantModel::acceleration` computes it.
#[inline(always)]
fn acceleration<T: Trig, const N: usize>(
    p: &Params<N>,
    q: &[[f64; N]; JOINTS],
    dq: &[[f64; N]; JOINTS],
    tau: &[[f64; N]; JOINTS],
) -> [[f64; N]; JOINTS] {
    let mut out = [[0.0; N]; JOINTS];
    let [cos1, sin2, cos2, cos12] = T::arm(&q[0], &q[1]);
    for i in 0..N {
        let (v0, v1) = (dq[0][i], dq[1][i]);
        let (c1, c2, s2, c12) = (cos1[i], cos2[i], sin2[i], cos12[i]);
        let m11 = p.m1l1l1[i] + p.m2[i] * (p.l1l1_l2l2[i] + p.two_l1l2[i] * c2);
        let m12 = p.m2l2l2[i] + p.m2l1l2[i] * c2;
        let m22 = p.m2l2l2[i];
        let h = p.m2l1l2[i] * s2;
        let cor0 = -h * v1 * v1 - 2.0 * h * v0 * v1;
        let cor1 = h * v0 * v0;
        let g1 = p.m2l2g[i] * c12;
        let g0 = g1 + p.m12l1g[i] * c1;
        let f0 = p.visc[0][i] * v0 + p.coul[0][i] * sign(v0);
        let f1 = p.visc[1][i] * v1 + p.coul[1][i] * sign(v1);
        let d0 = p.dist[0][i] * c1;
        let d1 = p.dist[1][i] * c2;
        let r0 = tau[0][i] - cor0 - g0 - f0 - d0;
        let r1 = tau[1][i] - cor1 - g1 - f1 - d1;
        let det = m11 * m22 - m12 * m12;
        out[0][i] = (m22 * r0 - m12 * r1) / det;
        out[1][i] = (m11 * r1 - m12 * r0) / det;
    }
    out
}

/// Streaming form of `npd_model::metrics::joint_metrics` for one lane and joint.
#[derive(Clone, Copy)]
struct Acc {
    q0: f64,
    direction: f64,
    amplitude: f64,
    band: f64,
    target: f64,
    last_outside: Option<u64>,
    overshoot: f64,
    t10: Option<f64>,
    t90: Option<f64>,
    iae: f64,
    max_tau: f64,
    saturated: u64,
    last_q: f64,
}

impl Acc {
    fn new(q0: f64, target: f64) -> Acc {
        let step = target - q0;
        let amplitude = step.abs();
        Acc {
            q0,
            direction: if step >= 0.0 { 1.0 } else { -1.0 },
            amplitude,
            band: SETTLING_BAND * amplitude,
            target,
            last_outside: None,
            overshoot: 0.0,
            t10: None,
            t90: None,
            iae: -0.0,
            max_tau: 0.0,
            saturated: 0,
            last_q: f64::NAN,
        }
    }

    #[inline(always)]
    fn sample(&mut self, k: u64, t: f64, q: f64, tau_cmd: f64, limit: f64) {
        let e = self.target - q;
        // Written so that a NaN sample counts as outside, as in `settling_time`.
        let inside = e.abs() <= self.band;
        if !inside {
            self.last_outside = Some(k);
        }
        self.overshoot = self.overshoot.max((q - self.target) * self.direction);
        if self.amplitude > 0.0 {
            let progress = (q - self.q0) * self.direction / self.amplitude;
            if self.t10.is_none() && progress >= 0.1 {
                self.t10 = Some(t);
            }
            if self.t90.is_none() && progress >= 0.9 {
                self.t90 = Some(t);
            }
        }
        self.iae += e.abs();
        self.max_tau = self.max_tau.max(tau_cmd.abs());
        self.saturated += u64::from(tau_cmd.abs() > limit);
        self.last_q = q;
    }

    fn finish(&self, cfg: &Config, steps: u64) -> JointMetrics {
        let settling_time_s = match self.last_outside {
            Some(k) if k + 1 == steps => None,
            Some(k) => Some(cfg.loop_.time_of_step(k + 1)),
            None => Some(cfg.loop_.time_of_step(0)),
        };
        JointMetrics {
            settling_time_s,
            overshoot_pct: if self.amplitude > 0.0 {
                100.0 * self.overshoot / self.amplitude
            } else {
                0.0
            },
            rise_time_s: match (self.t10, self.t90) {
                (Some(a), Some(b)) => Some(b - a),
                _ => None,
            },
            final_error_rad: self.target - self.last_q,
            iae: self.iae * cfg.loop_.period_s(),
            max_abs_torque_cmd_nm: self.max_tau,
            saturated_steps: self.saturated,
        }
    }
}

/// Simulates `N` experiments in lock step with [`Exact`] trigonometry, bit
/// for bit as `npd sim`. They must share the loop settings (rate, duration,
/// substeps); plants, gains, gravity models, initial states and targets may
/// all differ.
pub fn simulate_lanes<const N: usize>(cfgs: &[Config; N]) -> [Result<Outcome, SimError>; N] {
    simulate_lanes_with::<Exact, N>(cfgs)
}

/// [`simulate_lanes`] with the trigonometry of `T` ([`Fast`] for searches),
/// compiled for the widest vector instructions this CPU has ([`Isa::best`]).
pub fn simulate_lanes_with<T: Trig, const N: usize>(
    cfgs: &[Config; N],
) -> [Result<Outcome, SimError>; N] {
    simulate_lanes_on::<T, N>(Isa::best::<T>(N), cfgs)
}

/// Vector instruction sets the batched loop is compiled for. The build
/// targets baseline x86-64 (SSE2: two f64 per instruction); the loop is also
/// compiled with AVX2 (four) and AVX-512F (eight) and chosen at run time, so
/// the binary still runs on any x86-64. None of them enables FMA, and Rust
/// never contracts a product and a sum into one, so every lane's arithmetic
/// rounds as the scalar code's whatever the instruction set (the bit-for-bit
/// test runs each one this CPU has).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The build's target: SSE2 on x86-64, whatever the target has elsewhere.
    Baseline,
    /// x86-64 with AVX2: 256-bit vectors.
    Avx2,
    /// x86-64 with AVX-512F: 512-bit vectors.
    Avx512,
}

impl Isa {
    /// Every instruction set, narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Baseline, Isa::Avx2, Isa::Avx512];

    /// Whether this CPU can run the loop compiled for `self`.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx2 | Isa::Avx512 => false,
        }
    }

    /// The instruction set [`simulate_lanes_with`] uses for `lanes` lanes
    /// of `T`: AVX-512 for eight lanes or more of [`Fast`], else AVX2, else
    /// the baseline. Measured on this VM (`benches/batch.rs`): AVX-512 is
    /// the fastest for 8 lanes of `Fast` but slower than AVX2 for 4 lanes,
    /// and slower for [`Exact`], whose libm calls save the wide registers.
    pub fn best<T: Trig>(lanes: usize) -> Isa {
        if lanes >= 8 && !T::CALLS_LIBM && Isa::Avx512.is_available() {
            Isa::Avx512
        } else if Isa::Avx2.is_available() {
            Isa::Avx2
        } else {
            Isa::Baseline
        }
    }
}

/// [`simulate_lanes_with`] compiled for `isa`.
///
/// # Panics
/// If this CPU lacks `isa` ([`Isa::is_available`]).
pub fn simulate_lanes_on<T: Trig, const N: usize>(
    isa: Isa,
    cfgs: &[Config; N],
) -> [Result<Outcome, SimError>; N] {
    assert!(isa.is_available(), "this CPU has no {isa:?}");
    match isa {
        Isa::Baseline => lanes_loop::<T, N>(cfgs),
        // SAFETY: the CPU has the features, checked above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { lanes_loop_avx2::<T, N>(cfgs) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { lanes_loop_avx512::<T, N>(cfgs) },
        #[cfg(not(target_arch = "x86_64"))]
        Isa::Avx2 | Isa::Avx512 => unreachable!("checked by is_available"),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn lanes_loop_avx2<T: Trig, const N: usize>(cfgs: &[Config; N]) -> [Result<Outcome, SimError>; N] {
    lanes_loop::<T, N>(cfgs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn lanes_loop_avx512<T: Trig, const N: usize>(
    cfgs: &[Config; N],
) -> [Result<Outcome, SimError>; N] {
    lanes_loop::<T, N>(cfgs)
}

/// The loop itself, inlined into each instruction set's copy.
#[inline(always)]
fn lanes_loop<T: Trig, const N: usize>(cfgs: &[Config; N]) -> [Result<Outcome, SimError>; N] {
    let lp = cfgs[0].loop_;
    assert!(
        cfgs.iter().all(|c| c.loop_ == lp),
        "a batch shares one [loop]"
    );
    let p = Params::new(cfgs);
    let steps = lp.steps();
    let period = lp.period_s();
    let h = period / f64::from(lp.integrator_substeps.max(1));
    let (half, sixth) = (h / 2.0, h / 6.0);
    let mut q: [[f64; N]; JOINTS] =
        std::array::from_fn(|j| std::array::from_fn(|i| cfgs[i].initial_q[j]));
    let mut dq: [[f64; N]; JOINTS] =
        std::array::from_fn(|j| std::array::from_fn(|i| cfgs[i].initial_dq[j]));
    let mut acc: [[Acc; JOINTS]; N] =
        std::array::from_fn(|i| std::array::from_fn(|j| Acc::new(q[j][i], cfgs[i].target_q[j])));
    let mut itae = [-0.0f64; N];
    let mut diverged: [Option<u64>; N] = [None; N];
    let mut tau_cmd = [[0.0; N]; JOINTS];
    let mut tau = [[0.0; N]; JOINTS];
    for k in 0..steps {
        let t = lp.time_of_step(k);
        // The controller, eq. (6) or eqs. (9)-(10), with its own G(q).
        let sum: [f64; N] = std::array::from_fn(|i| q[0][i] + q[1][i]);
        let (cos1, cos12) = (T::cos(&q[0]), T::cos(&sum));
        for i in 0..N {
            let g1 = p.c_m2l2g[i] * cos12[i];
            let g = [g1 + p.c_m12l1g[i] * cos1[i], g1];
            for j in 0..JOINTS {
                let e = p.target[j][i] - q[j][i];
                let e2 = e * e;
                let kp = p.a[j][i] + p.b[j][i] * e2;
                let kd = p.d[j][i] / (p.eps[i] + p.c[i] * e2);
                let cmd = kp * e - kd * dq[j][i] + g[j];
                tau_cmd[j][i] = cmd;
                let lim = p.limit[j][i];
                tau[j][i] = if cmd > lim {
                    lim
                } else if cmd < -lim {
                    -lim
                } else {
                    cmd
                };
            }
        }
        // Scoring and the finite-state check of `simulate`, per lane.
        for i in 0..N {
            if diverged[i].is_some() {
                continue;
            }
            if !(q[0][i].is_finite()
                && q[1][i].is_finite()
                && dq[0][i].is_finite()
                && dq[1][i].is_finite())
            {
                diverged[i] = Some(k);
                continue;
            }
            let mut s = -0.0;
            for j in 0..JOINTS {
                acc[i][j].sample(k, t, q[j][i], tau_cmd[j][i], p.limit[j][i]);
                s += t * (p.target[j][i] - q[j][i]).abs();
            }
            itae[i] += s;
        }
        // The plant: RK4 under a zero-order hold, as `Plant::step`.
        for _ in 0..lp.integrator_substeps.max(1) {
            let k1v = acceleration::<T, N>(&p, &q, &dq, &tau);
            let k1q = dq;
            let mut q2 = q;
            let mut v2 = dq;
            for j in 0..JOINTS {
                for i in 0..N {
                    q2[j][i] = q[j][i] + k1q[j][i] * half;
                    v2[j][i] = dq[j][i] + k1v[j][i] * half;
                }
            }
            let k2v = acceleration::<T, N>(&p, &q2, &v2, &tau);
            let k2q = v2;
            let mut q3 = q;
            let mut v3 = dq;
            for j in 0..JOINTS {
                for i in 0..N {
                    q3[j][i] = q[j][i] + k2q[j][i] * half;
                    v3[j][i] = dq[j][i] + k2v[j][i] * half;
                }
            }
            let k3v = acceleration::<T, N>(&p, &q3, &v3, &tau);
            let k3q = v3;
            let mut q4 = q;
            let mut v4 = dq;
            for j in 0..JOINTS {
                for i in 0..N {
                    q4[j][i] = q[j][i] + k3q[j][i] * h;
                    v4[j][i] = dq[j][i] + k3v[j][i] * h;
                }
            }
            let k4v = acceleration::<T, N>(&p, &q4, &v4, &tau);
            let k4q = v4;
            for j in 0..JOINTS {
                for i in 0..N {
                    q[j][i] += (k1q[j][i] + k2q[j][i] * 2.0 + k3q[j][i] * 2.0 + k4q[j][i]) * sixth;
                    dq[j][i] += (k1v[j][i] + k2v[j][i] * 2.0 + k3v[j][i] * 2.0 + k4v[j][i]) * sixth;
                }
            }
        }
    }
    std::array::from_fn(|i| match diverged[i] {
        Some(step) => Err(SimError::Diverged {
            step,
            t_s: lp.time_of_step(step),
        }),
        None => Ok(Outcome {
            joints: (0..JOINTS)
                .map(|j| acc[i][j].finish(&cfgs[i], steps))
                .collect(),
            itae: itae[i] * period,
        }),
    })
}

/// Simulates every config, [`LANES`] at a time, the batches in parallel
/// (rayon). Results are in the order of `cfgs`. Configs must share the loop
/// settings; the last batch is padded with copies of its last config.
pub fn simulate_many<T: Trig>(cfgs: &[Config]) -> Vec<Result<Outcome, SimError>> {
    use rayon::prelude::*;
    cfgs.par_chunks(LANES)
        .flat_map_iter(|chunk| simulate_chunk::<T>(chunk))
        .collect()
}

/// Up to [`LANES`] configs in one batch on the calling thread (padded with
/// copies of the last one; four or fewer run as a 4-lane batch).
pub fn simulate_chunk<T: Trig>(chunk: &[Config]) -> Vec<Result<Outcome, SimError>> {
    fn padded<T: Trig, const N: usize>(
        chunk: &[Config],
        last: &Config,
    ) -> Vec<Result<Outcome, SimError>> {
        let lanes: [Config; N] = std::array::from_fn(|i| *chunk.get(i).unwrap_or(last));
        let mut out = simulate_lanes_with::<T, N>(&lanes).to_vec();
        out.truncate(chunk.len());
        out
    }
    let Some(last) = chunk.last() else {
        return Vec::new();
    };
    assert!(chunk.len() <= LANES, "a chunk has at most {LANES} configs");
    if chunk.len() <= 4 {
        padded::<T, 4>(chunk, last)
    } else {
        padded::<T, LANES>(chunk, last)
    }
}

#[cfg(test)]
mod tests;
