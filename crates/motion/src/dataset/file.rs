//! A dataset's file: every tensor and its metadata written atomically in one safetensors file, and
//! read back with every size and value checked before it is used.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::{Dataset, FORMAT, FileEntry};
use crate::error::{Error, Result};
use crate::layout::CHANNELS;
use crate::retarget::Proportions;

fn bytes<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// Writes the dataset atomically.
pub fn write(data: &Dataset, path: &Path) -> Result<()> {
    let fail = |problem: String| Error::Dataset { path: path.into(), problem };
    let n = data.len();
    let view = |dtype, shape: Vec<usize>, b| TensorView::new(dtype, shape, b).map_err(|e| fail(e.to_string()));
    let tensors = vec![
        ("windows", view(Dtype::F32, vec![n, CHANNELS, data.window], bytes(&data.windows))?),
        ("mean", view(Dtype::F32, vec![CHANNELS], bytes(&data.mean))?),
        ("std", view(Dtype::F32, vec![CHANNELS], bytes(&data.std))?),
        ("window_file", view(Dtype::I32, vec![n], bytes(&data.window_file))?),
        ("window_start", view(Dtype::I32, vec![n], bytes(&data.window_start))?),
        ("window_mirrored", view(Dtype::U8, vec![n], &data.window_mirrored)?),
        ("window_split", view(Dtype::U8, vec![n], &data.window_split)?),
    ];
    let files = serde_json::to_string(&data.files).map_err(|e| fail(e.to_string()))?;
    let metadata = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        ("frame_rate".into(), data.frame_rate.to_string()),
        ("window".into(), data.window.to_string()),
        ("step".into(), data.step.to_string()),
        ("quirks".into(), data.quirks.clone()),
        ("proportions".into(), data.proportions.clone()),
        ("bone_jitter".into(), data.bone_jitter.to_string()),
        ("turning".into(), data.turning.to_string()),
        ("reverse".into(), data.reverse.to_string()),
        ("tempo".into(), data.tempo.to_string()),
        ("shoulder_jitter".into(), data.shoulder_jitter.to_string()),
        ("root_weight".into(), data.root_weight.to_string()),
        ("arm_mix".into(), data.arm_mix.to_string()),
        ("mirror".into(), data.mirror.to_string()),
        ("channels".into(), CHANNELS.to_string()),
        (crate::features::VERSION_KEY.into(), data.features_version.to_string()),
        ("files".into(), files),
    ]);
    crate::fsutil::replace_with(path, |tmp| {
        safetensors::tensor::serialize_to_file(tensors, Some(metadata), tmp).map_err(|e| match e {
            safetensors::SafeTensorError::IoError(source) => source,
            other => std::io::Error::other(other.to_string()),
        })?;
        // The same windows and metadata, the same bytes.
        crate::fsutil::sort_safetensors_header_of(tmp)
    })
    .map_err(|source| Error::Io { path: path.into(), source })
}

/// Reads a dataset written by [`write()`].
pub fn read(path: &Path) -> Result<Dataset> {
    let buffer = std::fs::read(path).map_err(|source| Error::Io { path: path.into(), source })?;
    parse(&buffer, path)
}

/// A dataset from the bytes of a file; `path` names it in errors. Every size is checked against the
/// bytes present before anything is allocated from it.
pub fn parse(buffer: &[u8], path: &Path) -> Result<Dataset> {
    let meta = Metadata::read(buffer, path)?;
    let tensors = SafeTensors::deserialize(buffer).map_err(|e| meta.fail(e.to_string()))?;
    let get = |name: &str, dtype: Dtype| {
        let t = tensors.tensor(name).map_err(|e| meta.fail(format!("tensor `{name}`: {e}")))?;
        if t.dtype() != dtype {
            return Err(meta.fail(format!("tensor `{name}` is {:?}, expected {dtype:?}", t.dtype())));
        }
        Ok(t.data().to_vec())
    };
    let f32s = |b: Vec<u8>| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let i32s = |b: Vec<u8>| b.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let frame_rate = meta.frame_rate()?;
    let proportions = meta.proportions()?;
    let features_version =
        crate::features::read_version(meta.get(crate::features::VERSION_KEY)).map_err(|p| meta.fail(p))?;
    let bone_jitter = meta.optional("bone_jitter", 0.0, |a| (0.0..1.0).contains(&a), "a fraction in [0, 1)")?;
    let turning =
        meta.optional("turning", 0.0, |a| a.is_finite() && a >= 0.0, "a rate of 0 or more degrees a second")?;
    let root_weight = meta.optional("root_weight", 1.0, |w| w.is_finite() && w > 0.0, "a positive weight")?;
    let arm_mix = meta.optional("arm_mix", 0.0, |a| (0.0..=1.0).contains(&a), "a fraction in [0, 1]")?;
    let reverse = meta.optional("reverse", 0.0, |a| (0.0..=1.0).contains(&a), "a fraction in [0, 1]")?;
    let tempo = meta.optional("tempo", 0.0, |a| (0.0..=1.0).contains(&a), "an amount in [0, 1]")?;
    let shoulder_jitter =
        meta.optional("shoulder_jitter", 0.0, |a| (0.0..=45.0).contains(&a), "an angle in [0, 45] degrees")?;
    let files: Vec<FileEntry> = serde_json::from_str(meta.get("files").unwrap_or("[]"))
        .map_err(|e| meta.fail(format!("metadata `files`: {e}")))?;
    let data = Dataset {
        frame_rate,
        window: meta.count("window")?,
        step: meta.count("step")?,
        quirks: meta.get("quirks").unwrap_or_default().into(),
        proportions,
        bone_jitter,
        turning,
        root_weight,
        arm_mix,
        reverse,
        tempo,
        shoulder_jitter,
        mirror: meta.get("mirror") == Some("true"),
        features_version,
        files,
        windows: f32s(get("windows", Dtype::F32)?),
        window_file: i32s(get("window_file", Dtype::I32)?),
        window_start: i32s(get("window_start", Dtype::I32)?),
        window_mirrored: get("window_mirrored", Dtype::U8)?,
        window_split: get("window_split", Dtype::U8)?,
        mean: f32s(get("mean", Dtype::F32)?),
        std: f32s(get("std", Dtype::F32)?),
        skipped: Vec::new(),
        warnings: Vec::new(),
    };
    data.consistent().map_err(|p| meta.fail(p))?;
    Ok(data)
}

/// A dataset file's metadata, with the file's path for its errors.
struct Metadata<'a> {
    map: HashMap<String, String>,
    path: &'a Path,
}

impl<'a> Metadata<'a> {
    /// The metadata of the safetensors file in `buffer`, refused unless it is a Manifold dataset's.
    fn read(buffer: &[u8], path: &'a Path) -> Result<Self> {
        let fail = |problem: String| Error::Dataset { path: path.into(), problem };
        let (_, header) =
            SafeTensors::read_metadata(buffer).map_err(|e| fail(format!("not a safetensors file: {e}")))?;
        let meta = Metadata { map: header.metadata().clone().unwrap_or_default(), path };
        if meta.get("format") != Some(FORMAT) {
            return Err(fail(format!(
                "not a Manifold dataset (format `{}`); make one with `manifold prepare`",
                meta.get("format").unwrap_or("none")
            )));
        }
        Ok(meta)
    }

    fn fail(&self, problem: String) -> Error {
        Error::Dataset { path: self.path.into(), problem }
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.map.get(key).map(String::as_str)
    }

    fn text(&self, key: &str) -> Result<&str> {
        self.get(key).ok_or_else(|| self.fail(format!("metadata `{key}` missing")))
    }

    fn count(&self, key: &str) -> Result<usize> {
        let v = self.text(key)?;
        v.parse::<usize>().map_err(|_| self.fail(format!("metadata `{key}` is {v:?}, not a whole number")))
    }

    fn frame_rate(&self) -> Result<f64> {
        let v = self.text("frame_rate")?;
        v.parse().map_err(|_| self.fail(format!("metadata `frame_rate` is {v:?}, not a number")))
    }

    /// The proportions' name, [`Proportions::Source`]'s where it is absent.
    fn proportions(&self) -> Result<String> {
        match self.get("proportions") {
            None => Ok(Proportions::Source.name().into()),
            Some(p) if Proportions::parse(p).is_some() => Ok(p.into()),
            Some(p) => {
                let known: Vec<String> = Proportions::ALL.iter().map(|p| format!("`{}`", p.name())).collect();
                let problem =
                    format!("metadata `proportions` is {p:?}; a dataset is in {} proportions", known.join(", "));
                Err(self.fail(problem))
            }
        }
    }

    /// A number that datasets from before it was recorded lack: `default` when absent.
    fn optional(&self, key: &str, default: f32, valid: fn(f32) -> bool, what: &str) -> Result<f32> {
        match self.get(key) {
            None => Ok(default),
            Some(text) => match text.parse::<f32>() {
                Ok(x) if valid(x) => Ok(x),
                _ => Err(self.fail(format!("metadata `{key}` is {text:?}, not {what}"))),
            },
        }
    }
}

impl Dataset {
    /// Whether the parts agree, so that every window, file index and statistic a reader takes is
    /// there: a file that parses but disagrees with itself is refused here rather than panicking in
    /// the trainer or the viewer.
    fn consistent(&self) -> std::result::Result<(), String> {
        let n = self.len();
        if self.window == 0 || self.step == 0 || !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            return Err(format!(
                "window {}, step {} and frame rate {} must be positive",
                self.window, self.step, self.frame_rate
            ));
        }
        let values = n.checked_mul(CHANNELS * self.window);
        if values != Some(self.windows.len()) {
            return Err(format!(
                "{} window values for {n} windows of {CHANNELS} × {} frames",
                self.windows.len(),
                self.window
            ));
        }
        for (what, len) in [
            ("window_start", self.window_start.len()),
            ("window_mirrored", self.window_mirrored.len()),
            ("window_split", self.window_split.len()),
        ] {
            if len != n {
                return Err(format!("{what} has {len} entries for {n} windows"));
            }
        }
        if let Some(k) = (0..n).find(|&k| usize::try_from(self.window_file[k]).map_or(true, |f| f >= self.files.len()))
        {
            return Err(format!("window {k} names file {} of {}", self.window_file[k], self.files.len()));
        }
        if self.window_mirrored.iter().chain(&self.window_split).any(|&flag| flag > 1) {
            return Err("window_mirrored and window_split hold flags other than 0 and 1".into());
        }
        if self.mean.len() != CHANNELS || self.std.len() != CHANNELS {
            return Err(format!("{} means and {} deviations, expected {CHANNELS}", self.mean.len(), self.std.len()));
        }
        if !self.mean.iter().all(|m| m.is_finite()) || !self.std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err("the normalisation holds a non-finite mean or a deviation that is not positive".into());
        }
        Ok(())
    }
}
