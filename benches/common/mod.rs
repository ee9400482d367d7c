//! What several benches share.
use nalgebra::SVector;

/// 64 seeded states near `rest`: (q, v, q_d, v_d, a_d), the positions within
/// ±0.1 of it, the rates within ±0.5 (SI units).
pub fn states<const K: usize>(rest: SVector<f64, K>) -> Vec<[SVector<f64, K>; 5]> {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..64)
        .map(|_| {
            let mut v = [SVector::zeros(); 5];
            for (k, x) in v.iter_mut().enumerate() {
                *x = SVector::from_fn(|_, _| u() * if k == 0 { 0.2 } else { 1.0 });
                if k == 0 || k == 2 {
                    *x += rest;
                }
            }
            v
        })
        .collect()
}
