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
    let file = std::fs::File::open(path).map_err(|e| NpzError { path: path.into(), problem: e.to_string() })?;
    parse(file, path)
}

/// Every array of an archive read from `source`; `path` names it in errors.
pub fn parse(source: impl Read + std::io::Seek, path: &Path) -> Result<HashMap<String, NpyArray>, NpzError> {
    let fail = |problem: String| NpzError { path: path.into(), problem };
    let mut archive = zip::ZipArchive::new(source).map_err(|e| fail(format!("not an .npz (zip) archive: {e}")))?;
    let mut arrays = HashMap::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(|e| fail(e.to_string()))?;
        let name = entry.name().trim_end_matches(".npy").to_string();
        if entry.size() > 1 << 31 {
            return Err(fail(format!("{name}: {} bytes is too large", entry.size())));
        }
        let mut bytes = Vec::new();
        // The declared size was checked; read no more than it even if the data runs on.
        let declared = entry.size();
        (&mut entry).take(declared).read_to_end(&mut bytes).map_err(|e| fail(format!("{name}: {e}")))?;
        let array = parse_npy(&bytes).map_err(|problem| fail(format!("{name}: {problem}")))?;
        arrays.insert(name, array);
    }
    Ok(arrays)
}

fn parse_npy(bytes: &[u8]) -> Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an npy array".into());
    }
    let (header_len, start): (usize, usize) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        2 | 3 => return Err("truncated header".into()),
        version => return Err(format!("npy format version {version} is not one of 1, 2, 3")),
    };
    let header = bytes.get(start..start.saturating_add(header_len)).ok_or("truncated header")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    let Header { little_f8, shape } = Header::parse(header).map_err(|e| format!("header {header:?}: {e}"))?;
    let width = if little_f8 { 8 } else { 4 };
    let count = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).ok_or("the shape's size overflows")?;
    let body = &bytes[start + header_len..];
    if Some(body.len()) != count.checked_mul(width) {
        return Err(format!(
            "{} bytes of data for shape {shape:?}, expected {count} values of {width} bytes",
            body.len()
        ));
    }
    let data = if little_f8 {
        body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect()
    } else {
        body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    };
    Ok(NpyArray { shape, data })
}

/// The npy header, a Python dict literal such as `{'descr': '<f4', 'fortran_order': False,
/// 'shape': (256, 73, 25), }`, parsed strictly: exactly those three keys once each, a shape of
/// whole numbers, little-endian f4 or f8 in C order. Anything else is an error that says what.
struct Header {
    little_f8: bool,
    shape: Vec<usize>,
}

impl Header {
    fn parse(text: &str) -> Result<Header, String> {
        let mut rest = text.trim_end_matches([' ', '\n']).strip_prefix('{').ok_or("does not start with {")?;
        rest = rest.strip_suffix('}').ok_or("does not end with }")?;
        let (mut descr, mut fortran, mut shape) = (None, None, None);
        loop {
            rest = rest.trim_start();
            if rest.is_empty() {
                break;
            }
            let (key, after) = quoted(rest)?;
            rest = after.trim_start().strip_prefix(':').ok_or_else(|| format!("no `:` after '{key}'"))?.trim_start();
            match key {
                "descr" if descr.is_none() => {
                    let (value, after) = quoted(rest)?;
                    descr = Some(value);
                    rest = after;
                }
                "fortran_order" if fortran.is_none() => {
                    let (value, after) = boolean(rest).ok_or("fortran_order is neither True nor False")?;
                    fortran = Some(value);
                    rest = after;
                }
                "shape" if shape.is_none() => {
                    let (value, after) = tuple(rest)?;
                    shape = Some(value);
                    rest = after;
                }
                "descr" | "fortran_order" | "shape" => return Err(format!("'{key}' appears twice")),
                other => return Err(format!("unknown key '{other}'")),
            }
            rest = rest.trim_start();
            match rest.strip_prefix(',') {
                Some(after) => rest = after,
                None if rest.is_empty() => break,
                None => return Err(format!("expected `,` or `}}` before {rest:?}")),
            }
        }
        let little_f8 = match descr.ok_or("no 'descr'")? {
            "<f4" => false,
            "<f8" => true,
            other => return Err(format!("dtype '{other}' is not little-endian f4 or f8")),
        };
        if fortran.ok_or("no 'fortran_order'")? {
            return Err("Fortran order is not supported".into());
        }
        Ok(Header { little_f8, shape: shape.ok_or("no 'shape'")? })
    }
}

/// A Python `True` or `False` at the start of `text`, and what follows it.
fn boolean(text: &str) -> Option<(bool, &str)> {
    match text.strip_prefix("False") {
        Some(after) => Some((false, after)),
        None => text.strip_prefix("True").map(|after| (true, after)),
    }
}

/// A Python tuple of whole numbers at the start of `text` (`()`, `(5,)`, `(2, 3, )`), and what
/// follows it.
fn tuple(text: &str) -> Result<(Vec<usize>, &str), String> {
    let inner = text.strip_prefix('(').ok_or("shape is not a tuple")?;
    let close = inner.find(')').ok_or("shape's tuple is not closed")?;
    let tuple = inner[..close].trim();
    let mut dims: Vec<&str> = tuple.split(',').map(str::trim).collect();
    if dims.len() > 1 && dims.last() == Some(&"") {
        dims.pop(); // `(5,)`, `(2, 3, )`
    }
    let parse = |d: &&str| d.parse::<usize>().map_err(|_| format!("shape dimension {d:?} is not a whole number"));
    let shape = if tuple.is_empty() { Vec::new() } else { dims.iter().map(parse).collect::<Result<_, _>>()? };
    Ok((shape, &inner[close + 1..]))
}

/// A single-quoted Python string at the start of `text`, and what follows it.
fn quoted(text: &str) -> Result<(&str, &str), String> {
    let inner = text.strip_prefix('\'').ok_or_else(|| format!("expected a quoted string at {text:?}"))?;
    let end = inner.find('\'').ok_or("a string is not closed")?;
    Ok((&inner[..end], &inner[end + 1..]))
}

#[cfg(test)]
mod tests {
    use super::{Header, parse_npy};

    fn npy(header: &str, body: &[u8]) -> Vec<u8> {
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(body);
        out
    }

    #[test]
    fn numpy_headers_parse() {
        let h =
            Header::parse("{'descr': '<f4', 'fortran_order': False, 'shape': (256, 73, 25), }          \n").unwrap();
        assert_eq!((h.little_f8, h.shape), (false, vec![256, 73, 25]));
        assert_eq!(Header::parse("{'descr': '<f8', 'fortran_order': False, 'shape': (7,), }").unwrap().shape, [7]);
        assert!(Header::parse("{'shape': (), 'descr': '<f4', 'fortran_order': False}").unwrap().shape.is_empty());
        let bytes = npy("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n", &[0, 0, 128, 63, 0, 0, 0, 64]);
        assert_eq!(parse_npy(&bytes).unwrap().data, [1.0, 2.0]);
    }

    #[test]
    fn malformed_headers_are_errors_that_say_what() {
        for (header, says) in [
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (3, x), }", "\"x\" is not a whole number"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (3, -1), }", "\"-1\""),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), 'extra': 1}", "unknown key 'extra'"),
            ("{'descr': '<f4', 'fortran_order': False}", "no 'shape'"),
            ("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (3,)}", "twice"),
            ("{'descr': '>f4', 'fortran_order': False, 'shape': (3,)}", "'>f4'"),
            ("{'descr': '<f4', 'fortran_order': True, 'shape': (3,)}", "Fortran"),
            ("{'descr': '<f4' 'fortran_order': False, 'shape': (3,)}", "expected `,`"),
            ("'descr': '<f4'", "does not start with {"),
        ] {
            let error = Header::parse(header).err().unwrap_or_else(|| panic!("{header} parsed"));
            assert!(error.contains(says), "{header}: {error}");
        }
        let short = npy("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }\n", &[0; 8]);
        assert!(parse_npy(&short).unwrap_err().contains("8 bytes of data"), "a short body is refused");
        let huge = npy("{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296, 16), }\n", &[]);
        assert!(parse_npy(&huge).unwrap_err().contains("overflows"), "a size that overflows is refused");
    }
}
