//! Scalar functions: the platform's libm with `std` (faster), the `libm` crate without.

use crate::Real;

#[cfg(feature = "std")]
mod imp {
    use super::Real;
    #[inline]
    pub fn sincos(x: Real) -> (Real, Real) {
        x.sin_cos()
    }
    #[inline]
    pub fn atan2(y: Real, x: Real) -> Real {
        y.atan2(x)
    }
    #[inline]
    pub fn asin(x: Real) -> Real {
        x.asin()
    }
    #[inline]
    pub fn acos(x: Real) -> Real {
        x.acos()
    }
    #[inline]
    pub fn sqrt(x: Real) -> Real {
        x.sqrt()
    }
    #[inline]
    pub fn hypot(x: Real, y: Real) -> Real {
        x.hypot(y)
    }
}

#[cfg(not(feature = "std"))]
mod imp {
    use super::Real;
    #[inline]
    pub fn sincos(x: Real) -> (Real, Real) {
        libm::sincos(x)
    }
    #[inline]
    pub fn atan2(y: Real, x: Real) -> Real {
        libm::atan2(y, x)
    }
    #[inline]
    pub fn asin(x: Real) -> Real {
        libm::asin(x)
    }
    #[inline]
    pub fn acos(x: Real) -> Real {
        libm::acos(x)
    }
    #[inline]
    pub fn sqrt(x: Real) -> Real {
        libm::sqrt(x)
    }
    #[inline]
    pub fn hypot(x: Real, y: Real) -> Real {
        libm::hypot(x, y)
    }
}

pub use imp::*;

/// Keeps `Real` referenced in both configurations.
#[allow(dead_code)]
const _: Real = 0.0;
