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

use npd_model::config::ControlLawConfig;
use npd_model::metrics::{JointMetrics, SETTLING_BAND};
use npd_model::{Config, JOINTS};

use crate::scalar::SimError;

/// Lanes per batch used by [`simulate_many`] and [`simulate_chunk`]: one
/// AVX-512 vector, or two AVX2 vectors, per quantity. Measured on this VM
/// (`benches/batch.rs`, `Fast`, periods per CPU second): 8 lanes 4.4 M with
/// AVX-512, 3.9 M with AVX2; 4 lanes 3.4 M with AVX2. A chunk of four or
/// fewer runs as a 4-lane batch, so small sets are not padded to eight.
pub const LANES: usize = 8;

/// What one experiment gives: its metrics and the ITAE objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Step-response metrics per joint, as `Trajectory::metrics` computes them.
    pub joints: [JointMetrics; JOINTS],
    /// Σ_k Σ_j t_k |e_j(t_k)| · period (the tuner's ITAE).
    pub itae: f64,
}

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
        let arm = |c: &Config| c.robot.arm;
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
                let a = c.controller.gravity_model;
                a.masses_kg[1] * a.lengths_m[1] * a.gravity_mps2
            }),
            c_m12l1g: lane(&|c| {
                let a = c.controller.gravity_model;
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

/// How the lanes' sines and cosines are computed.
pub trait Trig {
    /// Whether the functions call libm, one lane at a time: such loops run
    /// slower with 512-bit vectors (each call saves and restores them).
    const CALLS_LIBM: bool;
    /// cos of every lane.
    fn cos<const N: usize>(x: &[f64; N]) -> [f64; N];
    /// (sin, cos) of every lane.
    fn sin_cos<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]);
    /// (cos q1, sin q2, cos q2, cos(q1 + q2)) of every lane: what eq. (1)
    /// needs of the configuration.
    #[inline(always)]
    fn arm<const N: usize>(q1: &[f64; N], q2: &[f64; N]) -> [[f64; N]; 4] {
        let sum: [f64; N] = std::array::from_fn(|i| q1[i] + q2[i]);
        let (sin2, cos2) = Self::sin_cos(q2);
        [Self::cos(q1), sin2, cos2, Self::cos(&sum)]
    }
}

/// `f64::sin`/`f64::cos` (the platform's libm), as `npd sim`: lanes equal
/// the scalar simulator bit for bit.
#[derive(Debug, Clone, Copy)]
pub struct Exact;

impl Trig for Exact {
    const CALLS_LIBM: bool = true;
    #[inline(always)]
    fn cos<const N: usize>(x: &[f64; N]) -> [f64; N] {
        x.map(f64::cos)
    }
    #[inline(always)]
    fn sin_cos<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
        (x.map(f64::sin), x.map(f64::cos))
    }
}

/// Branch-free sine and cosine over plain arrays, which the compiler
/// vectorises: reduction by multiples of π/2 in three parts (Cody and
/// Waite), then the minimax polynomials of fdlibm's `__kernel_sin` and
/// `__kernel_cos` on [−π/4, π/4]. Within about 1 ulp of libm, not bit
/// for bit, so metrics agree with `npd sim` to ~1e-12 rather than exactly
/// (tested to 1e-9). Lanes with arguments beyond ±1e6 rad (only a diverging
/// run gets there) fall back to [`Exact`], lane by lane, so that a lane's
/// results do not depend on the other lanes of its batch (tested).
#[derive(Debug, Clone, Copy)]
pub struct Fast;

const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
// fdlibm's constants, written as published (more digits than an f64 holds).
// π/2 in three parts of 33 bits, so k · PIO2_1 and k · PIO2_2 are exact for |k| < 2^20.
#[allow(clippy::excessive_precision)]
const PIO2_1: f64 = 1.57079632673412561417e+00;
#[allow(clippy::excessive_precision)]
const PIO2_2: f64 = 6.07710050630396597660e-11;
#[allow(clippy::excessive_precision)]
const PIO2_3: f64 = 2.02226624871116645580e-21;
// 1.5 · 2^52: adding and subtracting it rounds to the nearest integer.
const ROUNDER: f64 = 6_755_399_441_055_744.0;
#[allow(clippy::excessive_precision)]
const S: [f64; 6] = [
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
];
#[allow(clippy::excessive_precision)]
const C: [f64; 6] = [
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
];

impl Fast {
    #[inline(always)]
    fn kernel<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
        let mut sin = [0.0; N];
        let mut cos = [0.0; N];
        for i in 0..N {
            let y = x[i] * TWO_OVER_PI + ROUNDER;
            // The low bits of y hold k, the nearest integer to 2x/π.
            let quadrant = y.to_bits();
            let k = y - ROUNDER;
            let r = x[i] - k * PIO2_1 - k * PIO2_2 - k * PIO2_3;
            let z = r * r;
            let ps = S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * S[5])));
            let s = r + z * r * (S[0] + z * ps);
            let pc = z * (C[0] + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * C[5])))));
            let hz = 0.5 * z;
            let w = 1.0 - hz;
            let c = w + (((1.0 - w) - hz) + z * pc);
            // sin(r + kπ/2): quadrant 1 swaps to cos, quadrant 2 negates.
            let odd = quadrant & 1 == 1;
            let (a, b) = if odd { (c, s) } else { (s, c) };
            let sin_sign = (quadrant & 2) << 62;
            let cos_sign = (quadrant.wrapping_add(1) & 2) << 62;
            sin[i] = f64::from_bits(a.to_bits() ^ sin_sign);
            cos[i] = f64::from_bits(b.to_bits() ^ cos_sign);
        }
        (sin, cos)
    }

    #[inline(always)]
    fn in_range<const N: usize>(x: &[f64; N]) -> bool {
        x.iter().fold(true, |ok, v| ok & (v.abs() < 1e6))
    }
}

impl Trig for Fast {
    const CALLS_LIBM: bool = false;
    /// cos(q1 + q2) = cos q1 cos q2 − sin q1 sin q2 from the two kernels
    /// instead of a third kernel (a quarter of the loop's arithmetic): within
    /// 4e-16 absolutely of the cosine of the exact sum (tested), though not
    /// within a few ulp where cos(q1 + q2) is near 0.
    #[inline(always)]
    fn arm<const N: usize>(q1: &[f64; N], q2: &[f64; N]) -> [[f64; N]; 4] {
        let (s1, c1) = Self::kernel(q1);
        let (s2, c2) = Self::kernel(q2);
        let c12 = std::array::from_fn(|i| c1[i] * c2[i] - s1[i] * s2[i]);
        let mut out = [c1, s2, c2, c12];
        if !(Self::in_range(q1) && Self::in_range(q2)) {
            arm_out_of_range(q1, q2, &mut out);
        }
        out
    }
    #[inline(always)]
    fn cos<const N: usize>(x: &[f64; N]) -> [f64; N] {
        Self::sin_cos(x).1
    }
    #[inline(always)]
    fn sin_cos<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
        let (mut sin, mut cos) = Self::kernel(x);
        // Lane by lane, so a lane's result never depends on its neighbours.
        if !Self::in_range(x) {
            sin_cos_out_of_range(x, &mut sin, &mut cos);
        }
        (sin, cos)
    }
}

// The lanes out of the kernels' range, with libm, out of line: calls inside
// the hot loop would make it keep fewer values in registers.
#[cold]
#[inline(never)]
fn sin_cos_out_of_range<const N: usize>(x: &[f64; N], sin: &mut [f64; N], cos: &mut [f64; N]) {
    for i in 0..N {
        if !Fast::in_range(&[x[i]]) {
            (sin[i], cos[i]) = (x[i].sin(), x[i].cos());
        }
    }
}

#[cold]
#[inline(never)]
fn arm_out_of_range<const N: usize>(q1: &[f64; N], q2: &[f64; N], out: &mut [[f64; N]; 4]) {
    for i in 0..N {
        if !(Fast::in_range(&[q1[i]]) && Fast::in_range(&[q2[i]])) {
            let [c1, s2, c2, c12] = Exact::arm(&[q1[i]], &[q2[i]]);
            [out[0][i], out[1][i], out[2][i], out[3][i]] = [c1[0], s2[0], c2[0], c12[0]];
        }
    }
}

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
            joints: std::array::from_fn(|j| acc[i][j].finish(&cfgs[i], steps)),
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
mod tests {
    use super::*;
    use crate::scalar::simulate;
    use rand::{Rng, SeedableRng};
    use std::path::Path;

    fn paper(name: &str) -> Config {
        Config::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .join("configs")
                .join(name),
        )
        .unwrap()
    }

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
                        ap: [29.0, 33.6],
                        bp: [191.4, 11.8],
                        ad: [1.64, 0.167],
                        epsilon: 0.001,
                    }
                } else {
                    ControlLawConfig::Pd {
                        kp: [436.0, 117.6],
                        kd: [163.6, 30.5],
                    }
                };
                c = crate::perturbed(&c, 0.1, &mut rng);
                c.controller.gravity_model.masses_kg[0] *= rng.gen_range(0.9..1.1);
                c.initial_q = [rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5)];
                c.initial_dq = [rng.gen_range(-0.2..0.2), 0.0];
                c.target_q = [rng.gen_range(0.0..1.5), rng.gen_range(-1.0..1.5)];
                if i == 5 {
                    c.controller.law = ControlLawConfig::Pd {
                        kp: [1e9, 1e9],
                        kd: [1e9, 1e9],
                    };
                    c.robot.torque_limits_nm = [1e300, 1e300];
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
}
