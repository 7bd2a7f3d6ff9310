//! Helpers shared by the integration tests: the one GPU context, seeded data, the tolerance check,
//! central finite differences and the shared-data lookup.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

use manifold_core::Gpu;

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
    assert_eq!(
        got.len(),
        want.len(),
        "{what}: length {} against reference {}",
        got.len(),
        want.len()
    );
    let mut max_error = 0.0f32;
    let mut mismatches = Vec::new();
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let error = (g - w).abs();
        if !(error <= atol + w.abs() * rtol) {
            if mismatches.len() < 5 {
                mismatches.push(format!("[{i}] got {g} want {w}"));
            }
        }
        if error > max_error || error.is_nan() {
            max_error = error;
        }
    }
    assert!(
        mismatches.is_empty(),
        "{what}: max error {max_error:e} over atol {atol:e} + |ref| * rtol {rtol:e}; first mismatches: {}",
        mismatches.join(", ")
    );
}

/// Central finite differences of a scalar `loss` at `x`, checked against `analytic` (dloss/dx).
/// Perturbs at most `samples` coordinates spread over x.
pub fn assert_gradient(
    what: &str,
    loss: impl Fn(&[f32]) -> f64,
    x: &[f32],
    analytic: &[f32],
    samples: usize,
) {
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
    y.iter()
        .zip(r)
        .map(|(&a, &b)| f64::from(a) * f64::from(b))
        .sum()
}

/// `$MANIFOLD_SHARED/<relative>`, or `None` when the variable is unset, after printing that the
/// named test did not run and why. A set variable with a missing file fails, naming the path.
pub fn shared_file(test: &str, relative: &str) -> Option<PathBuf> {
    let Some(root) = std::env::var_os("MANIFOLD_SHARED") else {
        println!(
            "{test}: not run: MANIFOLD_SHARED is unset (set it to the folder holding data/, e.g. ../shared)"
        );
        return None;
    };
    let path = PathBuf::from(root).join(relative);
    assert!(
        path.is_file(),
        "{test}: MANIFOLD_SHARED is set but {} does not exist",
        path.display()
    );
    Some(path)
}

/// One array from an `.npz` file: its shape and its values as f32 (from `<f4` or `<f8`).
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A test-only reader for numpy `.npz` archives of little-endian float arrays in C order.
pub fn read_npz(path: &std::path::Path) -> std::collections::HashMap<String, NpyArray> {
    use std::io::Read;
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut archive =
        zip::ZipArchive::new(file).unwrap_or_else(|e| panic!("{}: not a zip: {e}", path.display()));
    let mut arrays = std::collections::HashMap::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).unwrap();
        let name = entry.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).unwrap();
        assert_eq!(&bytes[..6], b"\x93NUMPY", "{name}: not an npy array");
        let (header_len, start) = if bytes[6] == 1 {
            (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
        } else {
            (
                u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
                12,
            )
        };
        let header = std::str::from_utf8(&bytes[start..start + header_len]).unwrap();
        assert!(
            header.contains("'fortran_order': False"),
            "{name}: Fortran order is not supported"
        );
        let shape_text = header
            .split("'shape': (")
            .nth(1)
            .unwrap()
            .split(')')
            .next()
            .unwrap();
        let shape: Vec<usize> = shape_text
            .split(',')
            .filter_map(|d| d.trim().parse().ok())
            .collect();
        let body = &bytes[start + header_len..];
        let data: Vec<f32> = if header.contains("'<f4'") {
            body.chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect()
        } else if header.contains("'<f8'") {
            body.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32)
                .collect()
        } else {
            panic!("{name}: unsupported dtype in {header}");
        };
        assert_eq!(
            data.len(),
            shape.iter().product::<usize>(),
            "{name}: size does not match shape"
        );
        arrays.insert(name, NpyArray { shape, data });
    }
    arrays
}
