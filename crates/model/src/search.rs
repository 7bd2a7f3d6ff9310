//! Motion retrieval in hidden space: each window described by its hidden units, and the nearest
//! windows of an index to a query.
//!
//! The descriptor of hidden units H `(hidden, frames)` is each unit's mean and standard deviation
//! over time (2 × hidden values): the mean says which features a window holds, the deviation how
//! much they move. The Gram's diagonal is E\[h²\] = mean² + var, so this keeps that diagonal at
//! 1/128 of the Gram's size; the Gram's off-diagonal terms (which units move together) are left
//! out, so an index of 10⁵ windows is 200 MB rather than 26 GB. Distances are Euclidean after each
//! dimension is z-scored over the index, so no unit's scale dominates. The scan is brute force on
//! the CPU: 10⁵ × 512 multiply-adds per query take milliseconds, less than one upload to the GPU.
//!
//! The index file is safetensors: `descriptors` (N, D) and `scale` (2, D) as F32, `window_file`
//! and `window_start` (N) as I32, and metadata with the format, the window length, the model and
//! the file list (a JSON array). Everything read is checked against everything else before use.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

pub const FORMAT: &str = "manifold-index-1";

#[derive(Debug, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct IndexError {
    pub path: PathBuf,
    pub problem: String,
}

/// Each hidden unit's mean then standard deviation over the frames of `h` `(hidden, frames)`.
pub fn descriptor(h: &[f32], hidden: usize) -> Vec<f32> {
    let frames = h.len() / hidden.max(1);
    let mut out = vec![0.0f32; 2 * hidden];
    for c in 0..hidden {
        let row = &h[c * frames..(c + 1) * frames];
        let mean = row.iter().map(|&v| f64::from(v)).sum::<f64>() / frames.max(1) as f64;
        let var = row.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / frames.max(1) as f64;
        out[c] = mean as f32;
        out[hidden + c] = var.sqrt() as f32;
    }
    out
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Index {
    /// Descriptor length.
    pub dim: usize,
    /// `(N, dim)`, z-scored by `mean` and `std`.
    pub descriptors: Vec<f32>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub window_file: Vec<u32>,
    pub window_start: Vec<u32>,
    pub files: Vec<String>,
    /// Frames per window.
    pub window: usize,
    /// The checkpoint the descriptors come from, as given.
    pub model: String,
}

/// One match: the window's file, its first frame and the distance.
#[derive(Clone, Debug, PartialEq)]
pub struct Match {
    pub window: usize,
    pub file: usize,
    pub start: usize,
    pub distance: f32,
}

impl Index {
    /// An index of raw descriptors `(N, dim)`, z-scored over themselves.
    pub fn new(dim: usize, raw: Vec<f32>, window_file: Vec<u32>, window_start: Vec<u32>, files: Vec<String>) -> Index {
        let n = raw.len() / dim.max(1);
        let (mut mean, mut std) = (vec![0.0f32; dim], vec![1.0f32; dim]);
        for d in 0..dim {
            let column = || (0..n).map(|i| f64::from(raw[i * dim + d]));
            let m = column().sum::<f64>() / n.max(1) as f64;
            let s = (column().map(|v| (v - m).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
            mean[d] = m as f32;
            std[d] = if s > 1e-8 { s as f32 } else { 1.0 };
        }
        let descriptors = raw.iter().enumerate().map(|(i, &v)| (v - mean[i % dim]) / std[i % dim]).collect();
        Index { dim, descriptors, mean, std, window_file, window_start, files, window: 0, model: String::new() }
    }

    pub fn len(&self) -> usize {
        self.window_file.len()
    }

    pub fn is_empty(&self) -> bool {
        self.window_file.is_empty()
    }

    /// The `k` nearest windows to a raw descriptor, nearest first (ties by window order).
    pub fn nearest(&self, query: &[f32], k: usize) -> Vec<Match> {
        self.nearest_where(query, k, |_| true)
    }

    /// The `k` nearest windows whose file index `keep` accepts.
    pub fn nearest_where(&self, query: &[f32], k: usize, keep: impl Fn(usize) -> bool) -> Vec<Match> {
        if self.dim == 0 || query.len() != self.dim {
            return Vec::new();
        }
        let q: Vec<f32> = query.iter().enumerate().map(|(d, &v)| (v - self.mean[d]) / self.std[d]).collect();
        let mut scored: Vec<(f32, usize)> = self
            .descriptors
            .chunks_exact(self.dim)
            .enumerate()
            .filter(|&(i, _)| keep(self.window_file[i] as usize))
            .map(|(i, row)| (row.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum::<f32>(), i))
            .collect();
        let k = k.min(scored.len());
        if k > 0 && k < scored.len() {
            scored.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
        scored.truncate(k);
        scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        scored
            .into_iter()
            .map(|(d, i)| Match {
                window: i,
                file: self.window_file[i] as usize,
                start: self.window_start[i] as usize,
                distance: d.sqrt(),
            })
            .collect()
    }

    /// Writes the index atomically.
    pub fn write(&self, path: &Path) -> Result<(), IndexError> {
        let fail = |problem: String| IndexError { path: path.into(), problem };
        let f32s = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let i32s = |v: &[u32]| -> Vec<u8> { v.iter().flat_map(|&x| (x as i32).to_le_bytes()).collect() };
        let scale = [self.mean.as_slice(), self.std.as_slice()].concat();
        let owned = [
            ("descriptors", Dtype::F32, vec![self.len(), self.dim], f32s(&self.descriptors)),
            ("scale", Dtype::F32, vec![2, self.dim], f32s(&scale)),
            ("window_file", Dtype::I32, vec![self.len()], i32s(&self.window_file)),
            ("window_start", Dtype::I32, vec![self.len()], i32s(&self.window_start)),
        ];
        let views = owned
            .iter()
            .map(|(n, dtype, shape, bytes)| {
                let view = TensorView::new(*dtype, shape.clone(), bytes).map_err(|e| fail(format!("{n}: {e}")))?;
                Ok((n.to_string(), view))
            })
            .collect::<Result<Vec<_>, IndexError>>()?;
        let files = serde_json::to_string(&self.files).map_err(|e| fail(e.to_string()))?;
        let meta: HashMap<String, String> = [
            ("format", FORMAT.to_string()),
            ("window", self.window.to_string()),
            ("model", self.model.clone()),
            ("descriptor", "mean and std of each hidden unit over time, z-scored".into()),
            ("files", files),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let data = safetensors::tensor::serialize(views, Some(meta)).map_err(|e| fail(e.to_string()))?;
        manifold_motion::fsutil::write_atomic(path, &data).map_err(|e| fail(e.to_string()))
    }

    pub fn read(path: &Path) -> Result<Index, IndexError> {
        let buffer = std::fs::read(path).map_err(|e| IndexError { path: path.into(), problem: e.to_string() })?;
        Index::parse(&buffer, path)
    }

    /// An index from a file's bytes; every shape, count and index is checked against the others.
    pub fn parse(buffer: &[u8], path: &Path) -> Result<Index, IndexError> {
        let fail = |problem: String| IndexError { path: path.into(), problem };
        let (_, header) =
            SafeTensors::read_metadata(buffer).map_err(|e| fail(format!("not a readable safetensors file: {e}")))?;
        let meta = header.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(fail("not a Manifold index; make one with `manifold index`".into()));
        }
        let tensors = SafeTensors::deserialize(buffer).map_err(|e| fail(format!("corrupted tensors: {e}")))?;
        let tensors = Checked { tensors, path };
        let (shape, descriptors) = tensors.floats("descriptors")?;
        let (scale_shape, scale) = tensors.floats("scale")?;
        let [n, dim] = shape[..] else { return Err(fail(format!("descriptors have shape {shape:?}, not (N, D)"))) };
        if dim == 0 {
            return Err(fail("descriptors of no values".into()));
        }
        if scale_shape != [2, dim] {
            return Err(fail(format!("scale has shape {scale_shape:?}, expected [2, {dim}]")));
        }
        if let Some(i) = scale[dim..].iter().position(|&s| s <= 0.0) {
            let problem = format!("the std of descriptor value {i} is {}, not a positive scale", scale[dim + i]);
            return Err(fail(format!("{problem}: the file is damaged; build it again with `manifold index`")));
        }
        let (window_file, window_start) = (tensors.ints("window_file")?, tensors.ints("window_start")?);
        if window_file.len() != n || window_start.len() != n {
            return Err(fail(format!(
                "{n} descriptors but {} files and {} starts",
                window_file.len(),
                window_start.len()
            )));
        }
        let files: Vec<String> = serde_json::from_str(meta.get("files").map_or("", String::as_str))
            .map_err(|e| fail(format!("its file list is not a JSON array of strings: {e}")))?;
        if let Some(&bad) = window_file.iter().find(|&&f| f as usize >= files.len()) {
            return Err(fail(format!("a window names file {bad}, but the index lists {}", files.len())));
        }
        let window: usize = meta.get("window").and_then(|w| w.parse().ok()).filter(|&w| w > 0).ok_or_else(|| {
            fail(format!("window `{}` is not a frame count", meta.get("window").map_or("", String::as_str)))
        })?;
        Ok(Index {
            dim,
            descriptors,
            mean: scale[..dim].to_vec(),
            std: scale[dim..].to_vec(),
            window_file,
            window_start,
            files,
            window,
            model: meta.get("model").cloned().unwrap_or_default(),
        })
    }
}

/// An index file's tensors, each read with the checks it needs; `path` names the file in errors.
struct Checked<'a> {
    tensors: SafeTensors<'a>,
    path: &'a Path,
}

impl Checked<'_> {
    fn fail(&self, problem: String) -> IndexError {
        IndexError { path: self.path.into(), problem }
    }

    /// Tensor `name`'s shape and 4-byte words, refused unless it is of `dtype`.
    fn words(&self, name: &str, dtype: Dtype) -> Result<(Vec<usize>, Vec<[u8; 4]>), IndexError> {
        let t = self.tensors.tensor(name).map_err(|e| self.fail(format!("tensor `{name}`: {e}")))?;
        if t.dtype() != dtype {
            return Err(self.fail(format!("tensor `{name}` is {:?}, expected {dtype:?}", t.dtype())));
        }
        Ok((t.shape().to_vec(), t.data().chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()))
    }

    /// An f32 tensor, every value finite.
    fn floats(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>), IndexError> {
        let (shape, words) = self.words(name, Dtype::F32)?;
        let data: Vec<f32> = words.into_iter().map(f32::from_le_bytes).collect();
        match data.iter().position(|v| !v.is_finite()) {
            Some(i) => Err(self.fail(format!("tensor `{name}` holds {} at index {i}: the file is damaged", data[i]))),
            None => Ok((shape, data)),
        }
    }

    /// An i32 list, every value ≥ 0.
    fn ints(&self, name: &str) -> Result<Vec<u32>, IndexError> {
        let (shape, words) = self.words(name, Dtype::I32)?;
        let values: Vec<i32> = words.into_iter().map(i32::from_le_bytes).collect();
        if shape.len() != 1 || values.iter().any(|&v| v < 0) {
            return Err(self.fail(format!("tensor `{name}` must be one list of numbers ≥ 0")));
        }
        Ok(values.into_iter().map(|v| v as u32).collect())
    }
}
