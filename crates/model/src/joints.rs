//! [`JointVec`]: one number per joint of an arm with up to [`MAX_JOINTS`]
//! joints, `Copy` and without allocation, so configs and per-step records
//! stay plain values the real-time loop can copy.
//!
//! The small methods are `#[inline]`: every per-joint index in the loop's
//! processes goes through `Deref` from another crate, which Rust does not
//! inline across crates by itself.

use std::fmt;
use std::ops::{Deref, DerefMut};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The most joints an arm may have: the length of every per-joint array on
/// the wire (protocol v2, docs/protocol.md) and in a config.
pub const MAX_JOINTS: usize = 16;

/// One value per joint, in the chain's joint order: a slice of length
/// `len() ≤ MAX_JOINTS` held inline. Dereferences to `[f64]`; serialised
/// as a list of `len()` numbers.
#[derive(Clone, Copy)]
pub struct JointVec {
    len: u8,
    values: [f64; MAX_JOINTS],
}

/// A list longer than [`MAX_JOINTS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{len} joints, more than the {MAX_JOINTS} npd-rt takes")]
pub struct TooManyJoints {
    /// Length of the list given.
    pub len: usize,
}

impl JointVec {
    /// `n` zeros.
    ///
    /// # Panics
    /// If `n > MAX_JOINTS` (a programming error: lengths come from a
    /// validated config or chain).
    #[inline]
    pub fn zeros(n: usize) -> JointVec {
        JointVec::splat(n, 0.0)
    }

    /// The values of `xs`, in a `const` (fails to compile, or panics, if
    /// `N > MAX_JOINTS`).
    pub const fn new<const N: usize>(xs: [f64; N]) -> JointVec {
        assert!(N <= MAX_JOINTS, "more joints than MAX_JOINTS");
        let mut values = [0.0; MAX_JOINTS];
        let mut j = 0;
        while j < N {
            values[j] = xs[j];
            j += 1;
        }
        JointVec {
            len: N as u8,
            values,
        }
    }

    /// `n` copies of `x` (panics as [`JointVec::zeros`]).
    #[inline]
    pub fn splat(n: usize, x: f64) -> JointVec {
        assert!(n <= MAX_JOINTS, "{n} joints > MAX_JOINTS");
        let mut values = [0.0; MAX_JOINTS];
        values[..n].fill(x);
        JointVec {
            len: n as u8,
            values,
        }
    }

    /// The values of `xs`, or an error when there are more than
    /// [`MAX_JOINTS`].
    #[inline]
    pub fn try_from_slice(xs: &[f64]) -> Result<JointVec, TooManyJoints> {
        if xs.len() > MAX_JOINTS {
            return Err(TooManyJoints { len: xs.len() });
        }
        let mut v = JointVec::zeros(xs.len());
        v.copy_from_slice(xs);
        Ok(v)
    }

    /// `f(j)` for each joint `j < n` (panics as [`JointVec::zeros`]).
    pub fn from_fn(n: usize, mut f: impl FnMut(usize) -> f64) -> JointVec {
        let mut v = JointVec::zeros(n);
        for (j, x) in v.iter_mut().enumerate() {
            *x = f(j);
        }
        v
    }

    /// `f` of each value.
    pub fn map(&self, mut f: impl FnMut(f64) -> f64) -> JointVec {
        JointVec::from_fn(self.len(), |j| f(self[j]))
    }

    /// The first `n` values of a wire array (`n ≤ MAX_JOINTS`).
    #[inline]
    pub fn from_padded(padded: &[f64; MAX_JOINTS], n: usize) -> JointVec {
        let mut v = JointVec::zeros(n);
        v.copy_from_slice(&padded[..n]);
        v
    }

    /// The values followed by zeros: a wire array.
    #[inline]
    pub fn padded(&self) -> [f64; MAX_JOINTS] {
        self.values
    }

    /// The two values of a two-joint vector (the paper's arm).
    ///
    /// # Panics
    /// If the length is not 2.
    #[inline]
    pub fn pair(&self) -> [f64; 2] {
        assert_eq!(self.len(), 2, "a two-joint vector was expected");
        [self.values[0], self.values[1]]
    }

    /// As an nalgebra vector (allocates; for offline code).
    pub fn to_dvector(&self) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_column_slice(self)
    }
}

impl Default for JointVec {
    /// No joints (a field a log of an old format lacks).
    fn default() -> JointVec {
        JointVec::zeros(0)
    }
}

impl Deref for JointVec {
    type Target = [f64];
    #[inline]
    fn deref(&self) -> &[f64] {
        &self.values[..self.len as usize]
    }
}

impl DerefMut for JointVec {
    #[inline]
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.values[..self.len as usize]
    }
}

impl AsRef<[f64]> for JointVec {
    #[inline]
    fn as_ref(&self) -> &[f64] {
        self
    }
}

impl PartialEq for JointVec {
    /// Equal lengths and equal values (the padding is never compared).
    #[inline]
    fn eq(&self, other: &JointVec) -> bool {
        **self == **other
    }
}

impl fmt::Debug for JointVec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&**self, f)
    }
}

impl<const N: usize> From<[f64; N]> for JointVec {
    /// # Panics
    /// If `N > MAX_JOINTS` (fixed at compile time by the caller).
    fn from(xs: [f64; N]) -> JointVec {
        JointVec::new(xs)
    }
}

impl From<nalgebra::Vector2<f64>> for JointVec {
    #[inline]
    fn from(v: nalgebra::Vector2<f64>) -> JointVec {
        JointVec::from([v[0], v[1]])
    }
}

impl From<JointVec> for nalgebra::Vector2<f64> {
    /// # Panics
    /// If the length is not 2.
    #[inline]
    fn from(v: JointVec) -> nalgebra::Vector2<f64> {
        nalgebra::Vector2::from(v.pair())
    }
}

impl Serialize for JointVec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (**self).serialize(s)
    }
}

impl<'de> Deserialize<'de> for JointVec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<JointVec, D::Error> {
        let xs = Vec::<f64>::deserialize(d)?;
        JointVec::try_from_slice(&xs).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_its_length_and_pads_with_zeros() {
        let v = JointVec::from([1.0, -2.0, 3.5]);
        assert_eq!(v.len(), 3);
        assert_eq!(&*v, &[1.0, -2.0, 3.5]);
        let p = v.padded();
        assert_eq!(&p[..3], &[1.0, -2.0, 3.5]);
        assert!(p[3..].iter().all(|&x| x == 0.0));
        assert_eq!(JointVec::from_padded(&p, 3), v);
    }

    #[test]
    fn equality_is_of_the_values_only() {
        let mut a = JointVec::from([1.0, 2.0, 9.0]);
        let b = JointVec::from([1.0, 2.0]);
        assert_ne!(a, b);
        a = JointVec::try_from_slice(&a[..2]).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn serialises_as_a_list_and_refuses_too_many() {
        let v = JointVec::from([0.5, 0.25]);
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(json, "[0.5,0.25]");
        let back: JointVec = serde_json::from_str(&json).unwrap();
        assert_eq!(back, v);
        let long = serde_json::to_string(&vec![0.0; MAX_JOINTS + 1]).unwrap();
        let err = serde_json::from_str::<JointVec>(&long).unwrap_err();
        assert!(err.to_string().contains("17 joints"), "{err}");
    }
}
