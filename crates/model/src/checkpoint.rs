//! Checkpoints: one safetensors file that Python can open, holding a model's parameters (and, when
//! training, its Adam moments), the normalisation its inputs need, and metadata strings.
//!
//! | tensor | content |
//! |---|---|
//! | `param/<name>` | parameter values, e.g. `param/encoder.weight` (256, 73, 25) |
//! | `adam.m/<name>`, `adam.v/<name>` | Adam's moments (training checkpoints only) |
//! | `mean`, `std` | the input normalisation, (73,) |
//!
//! Metadata: `format`, `arch`, and whatever the writer adds (`quirks`, `joint_map`, `source`, `step`…).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

pub const FORMAT: &str = "manifold-checkpoint-1";

/// Metadata: the features version of the windows a model was trained on ([`Checkpoint::features_version`]).
pub const FEATURES_VERSION_KEY: &str = manifold_motion::features::VERSION_KEY;

#[derive(Debug, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct CheckpointError {
    pub path: PathBuf,
    pub problem: String,
}

/// A named tensor: shape and f32 values.
#[derive(Clone, Debug, PartialEq)]
pub struct Named {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Adam's first and second moments, one vector per parameter; empty for a parameter that is not
/// trained (a frozen model carried along, such as the CAE inside a trajectory-network checkpoint).
pub type Moments = (Vec<Vec<f32>>, Vec<Vec<f32>>);

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Checkpoint {
    pub arch: String,
    pub params: Vec<Named>,
    /// Adam's first and second moments, in `params` order.
    pub adam: Option<Moments>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub meta: BTreeMap<String, String>,
}

impl Checkpoint {
    pub fn param(&self, name: &str) -> Option<&Named> {
        self.params.iter().find(|p| p.name == name)
    }

    /// The body its features are in (metadata `proportions`, as its training data was prepared):
    /// `source` where none is recorded (the released weights, and checkpoints from before it was).
    /// A value this version does not know is the error's text: read as another body, clips would
    /// reach the network unlike what it learnt.
    pub fn proportions(&self) -> Result<manifold_motion::retarget::Proportions, String> {
        use manifold_motion::retarget::Proportions;
        match self.meta.get("proportions") {
            None => Ok(Proportions::Source),
            Some(name) => Proportions::parse(name).ok_or_else(|| {
                let known = Proportions::ALL.map(Proportions::name).join(", ");
                format!("metadata `proportions` is {name:?}; this version reads {known} (a checkpoint from a newer version?)")
            }),
        }
    }

    /// The [`features::VERSION`](manifold_motion::features::VERSION) its training windows were
    /// computed in (metadata [`FEATURES_VERSION_KEY`]): 1 where none is recorded (checkpoints from
    /// before it was, and the released weights). A version newer than this build's is the error's text.
    pub fn features_version(&self) -> Result<u32, String> {
        manifold_motion::features::read_version(self.meta.get(FEATURES_VERSION_KEY).map(String::as_str))
    }

    /// Writes the checkpoint atomically: a temporary file beside `path`, then a rename, so an
    /// interrupted write leaves the previous checkpoint whole.
    pub fn write(&self, path: &Path) -> Result<(), CheckpointError> {
        let fail = |problem: String| CheckpointError { path: path.into(), problem };
        let bytes = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        for p in &self.params {
            owned.push((format!("param/{}", p.name), p.shape.clone(), bytes(&p.data)));
        }
        if let Some((m, v)) = &self.adam {
            for (p, (m, v)) in self.params.iter().zip(m.iter().zip(v)) {
                if m.is_empty() {
                    continue;
                }
                owned.push((format!("adam.m/{}", p.name), p.shape.clone(), bytes(m)));
                owned.push((format!("adam.v/{}", p.name), p.shape.clone(), bytes(v)));
            }
        }
        owned.push(("mean".into(), vec![self.mean.len()], bytes(&self.mean)));
        owned.push(("std".into(), vec![self.std.len()], bytes(&self.std)));
        let views = owned
            .iter()
            .map(|(n, s, b)| {
                Ok((n.clone(), TensorView::new(Dtype::F32, s.clone(), b).map_err(|e| fail(format!("{n}: {e}")))?))
            })
            .collect::<Result<Vec<_>, CheckpointError>>()?;
        let mut meta: HashMap<String, String> = self.meta.clone().into_iter().collect();
        meta.insert("format".into(), FORMAT.into());
        meta.insert("arch".into(), self.arch.clone());
        meta.insert("params".into(), self.params.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(","));
        let mut data = safetensors::tensor::serialize(views, Some(meta)).map_err(|e| fail(e.to_string()))?;
        manifold_motion::fsutil::sort_safetensors_header(&mut data);
        manifold_motion::fsutil::write_atomic(path, &data).map_err(|e| fail(e.to_string()))
    }

    /// Reads a checkpoint; a truncated, corrupted or foreign file is an error that says which.
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let buffer = std::fs::read(path).map_err(|e| CheckpointError { path: path.into(), problem: e.to_string() })?;
        Checkpoint::parse(&buffer, path)
    }

    /// A checkpoint from the bytes of a file; `path` names it in errors. Every size is checked
    /// against the bytes present before anything is allocated from it.
    pub fn parse(buffer: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
        let fail = |problem: String| CheckpointError { path: path.into(), problem };
        let (_, header) = SafeTensors::read_metadata(buffer)
            .map_err(|e| fail(format!("not a readable safetensors file (truncated or corrupted?): {e}")))?;
        let mut meta: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(fail(format!(
                "not a Manifold checkpoint (format `{}`); make one with `train` or `manifold import-holden`",
                meta.get("format").map_or("none", |s| s)
            )));
        }
        let tensors = SafeTensors::deserialize(buffer).map_err(|e| fail(format!("corrupted tensors: {e}")))?;
        let get = |name: &str| -> Result<(Vec<usize>, Vec<f32>), CheckpointError> {
            let t = tensors.tensor(name).map_err(|e| fail(format!("tensor `{name}`: {e}")))?;
            if t.dtype() != Dtype::F32 {
                return Err(fail(format!("tensor `{name}` is {:?}, expected F32", t.dtype())));
            }
            let data: Vec<f32> =
                t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            // Training stops at a non-finite loss before it writes, so a NaN or an infinity here
            // means a damaged file, and would only come out later as NaN motion.
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(fail(format!("tensor `{name}` holds {} at index {i}: the file is damaged", data[i])));
            }
            Ok((t.shape().to_vec(), data))
        };
        let names: Vec<String> = meta
            .get("params")
            .map(|s| s.split(',').filter(|n| !n.is_empty()).map(String::from).collect())
            .unwrap_or_default();
        let mut params = Vec::with_capacity(names.len());
        for name in &names {
            let (shape, data) = get(&format!("param/{name}"))?;
            params.push(Named { name: name.clone(), shape, data });
        }
        let adam = if tensors.names().iter().any(|n| n.starts_with("adam.m/")) {
            let moment = |kind: &str, n: &str| {
                let key = format!("{kind}/{n}");
                if tensors.names().iter().any(|t| **t == key) { get(&key).map(|t| t.1) } else { Ok(Vec::new()) }
            };
            let m = names.iter().map(|n| moment("adam.m", n)).collect::<Result<Vec<_>, _>>()?;
            let v = names.iter().map(|n| moment("adam.v", n)).collect::<Result<Vec<_>, _>>()?;
            Some((m, v))
        } else {
            None
        };
        let arch = meta.remove("arch").unwrap_or_default();
        meta.remove("format");
        meta.remove("params");
        Ok(Checkpoint { arch, params, adam, mean: get("mean")?.1, std: get("std")?.1, meta })
    }
}
