//! The lanes' sines and cosines: libm's exactly ([`Exact`], bit for bit
//! with `npd sim`), or a vectorisable polynomial ([`Fast`]).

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
