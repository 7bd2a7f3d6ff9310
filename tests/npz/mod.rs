//! A test-only reader for numpy `.npz` archives.

/// One array from an `.npz` file: its shape and its values as f32 (from `<f4` or `<f8`).
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A test-only reader for numpy `.npz` archives of little-endian float arrays in C order.
pub fn read_npz(path: &std::path::Path) -> std::collections::HashMap<String, NpyArray> {
    use std::io::Read;
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut archive = zip::ZipArchive::new(file).unwrap_or_else(|e| panic!("{}: not a zip: {e}", path.display()));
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
            (u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, 12)
        };
        let header = std::str::from_utf8(&bytes[start..start + header_len]).unwrap();
        assert!(header.contains("'fortran_order': False"), "{name}: Fortran order is not supported");
        let shape_text = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
        let shape: Vec<usize> = shape_text.split(',').filter_map(|d| d.trim().parse().ok()).collect();
        let body = &bytes[start + header_len..];
        let data: Vec<f32> = if header.contains("'<f4'") {
            body.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
        } else if header.contains("'<f8'") {
            body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32).collect()
        } else {
            panic!("{name}: unsupported dtype in {header}");
        };
        assert_eq!(data.len(), shape.iter().product::<usize>(), "{name}: size does not match shape");
        arrays.insert(name, NpyArray { shape, data });
    }
    arrays
}
