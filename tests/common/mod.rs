//! Helpers shared by the integration tests: the one GPU context, seeded data, the tolerance check,
//! central finite differences and the shared-data lookup.
#![allow(dead_code)]

use std::sync::OnceLock;

use manifold_core::Gpu;

#[path = "../support/shared.rs"]
mod shared;
#[allow(unused_imports)]
pub use shared::shared_file;

/// The GPU every test in this binary shares. No adapter is a failure that names the fix.
pub fn gpu() -> &'static Gpu {
    static GPU: OnceLock<Gpu> = OnceLock::new();
    GPU.get_or_init(|| match Gpu::new() {
        Ok(gpu) => gpu,
        Err(error) => panic!("GPU tests need an adapter: {error}"),
    })
}

/// Deterministic data in [-1, 1) from SplitMix64.
pub fn seeded(len: usize, seed: u64) -> Vec<f32> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    (0..len)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// Fails unless every `|got - want| <= atol + |want| * rtol`; reports the max error and the first
/// mismatches.
pub fn assert_close(what: &str, got: &[f32], want: &[f32], atol: f32, rtol: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length {} against reference {}", got.len(), want.len());
    let mut max_error = 0.0f32;
    let mut failed = 0;
    let mut mismatches = Vec::new();
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let error = (g - w).abs();
        let ok = error <= atol + w.abs() * rtol; // false for NaN
        if !ok {
            failed += 1;
            if mismatches.len() < 5 {
                mismatches.push(format!("[{i}] got {g} want {w}"));
            }
        }
        if error > max_error || error.is_nan() {
            max_error = error;
        }
    }
    assert!(
        failed == 0,
        "{what}: {failed} of {} values off; max error {max_error:e} over atol {atol:e} + |ref| * rtol {rtol:e}; \
         first mismatches: {}",
        got.len(),
        mismatches.join(", ")
    );
}

/// Central finite differences of a scalar `loss` at `x`, checked against `analytic` (dloss/dx).
/// Perturbs at most `samples` coordinates spread over x.
pub fn assert_gradient(what: &str, loss: impl Fn(&[f32]) -> f64, x: &[f32], analytic: &[f32], samples: usize) {
    let eps = 1e-2f32;
    let stride = (x.len() / samples.max(1)).max(1);
    let mut probe = x.to_vec();
    let mut numeric = Vec::new();
    let mut expected = Vec::new();
    for i in (0..x.len()).step_by(stride) {
        probe[i] = x[i] + eps;
        let up = loss(&probe);
        probe[i] = x[i] - eps;
        let down = loss(&probe);
        probe[i] = x[i];
        numeric.push(((up - down) / (2.0 * f64::from(eps))) as f32);
        expected.push(analytic[i]);
    }
    assert_close(what, &expected, &numeric, 2e-3, 1e-2);
}

/// `sum(y * r)`: a scalar loss whose gradient with respect to y is r.
pub fn dot(y: &[f32], r: &[f32]) -> f64 {
    y.iter().zip(r).map(|(&a, &b)| f64::from(a) * f64::from(b)).sum()
}
