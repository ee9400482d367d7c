//! Scalar functions.

/// `(sin x, cos x)`. The `libm` crate's is used even with `std`: on this
/// project's machines it measured faster than glibc's `sin_cos` (hierarchical
/// control step 973 ns vs 1008 ns, RNEA on the Panda 349 ns vs 384 ns).
#[inline(always)]
pub fn sincos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}
