//! numpy `.npz` archives of little-endian float arrays in C order: how the authors released their
//! weights and normalisation.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// One array: its shape and its values as f32 (from `<f4` or `<f8`).
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct NpzError {
    pub path: PathBuf,
    pub problem: String,
}

/// Every array of the archive, by name (without `.npy`).
pub fn read(path: &Path) -> Result<HashMap<String, NpyArray>, NpzError> {
    let fail = |problem: String| NpzError { path: path.into(), problem };
    let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let mut archive = zip::ZipArchive::new(file).map_err(|e| fail(format!("not an .npz (zip) archive: {e}")))?;
    let mut arrays = HashMap::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(|e| fail(e.to_string()))?;
        let name = entry.name().trim_end_matches(".npy").to_string();
        if entry.size() > 1 << 31 {
            return Err(fail(format!("{name}: {} bytes is too large", entry.size())));
        }
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).map_err(|e| fail(format!("{name}: {e}")))?;
        let array = parse_npy(&bytes).map_err(|problem| fail(format!("{name}: {problem}")))?;
        arrays.insert(name, array);
    }
    Ok(arrays)
}

fn parse_npy(bytes: &[u8]) -> Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an npy array".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        _ => return Err("truncated header".into()),
    };
    let header = bytes.get(start..start + header_len).ok_or("truncated header")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    if !header.contains("'fortran_order': False") {
        return Err("Fortran order is not supported".into());
    }
    let shape_text = header.split("'shape': (").nth(1).and_then(|s| s.split(')').next()).ok_or("no shape")?;
    let shape: Vec<usize> = shape_text.split(',').filter_map(|d| d.trim().parse().ok()).collect();
    let body = &bytes[start + header_len..];
    let data: Vec<f32> = if header.contains("'<f4'") {
        body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    } else if header.contains("'<f8'") {
        body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect()
    } else {
        return Err(format!("unsupported dtype in {header}"));
    };
    if data.len() != shape.iter().product::<usize>() {
        return Err(format!("{} values for shape {shape:?}", data.len()));
    }
    Ok(NpyArray { shape, data })
}
