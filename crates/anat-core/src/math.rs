//! Scalar functions: the platform's libm when `std` is on (faster), the `libm`
//! crate otherwise.

/// `(sin x, cos x)`.
#[inline(always)]
pub fn sincos(x: f64) -> (f64, f64) {
    #[cfg(feature = "std")]
    {
        x.sin_cos()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sincos(x)
    }
}
