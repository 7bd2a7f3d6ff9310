//! Using a trained or imported model: `import-holden` and `reconstruct`, and the flags they share
//! with `eval`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_model::holden;
use manifold_model::manifold::{Corruption, Manifold};
use manifold_motion::bvh;
use manifold_motion::clip::{self, MODEL_FPS, Target};
use manifold_motion::metrics;
use manifold_motion::retarget::SkeletonChoice;

#[derive(clap::Args)]
pub struct ImportArgs {
    /// The released network_core.npz or network_footstepper.npz.
    network: PathBuf,
    /// Its normalisation: preprocess_core.npz for the CAE; preprocess_footstepper.npz and
    /// preprocess_core.npz (the footstepper reads root motion normalised as the CAE does) for Γ.
    #[arg(required = true, num_args = 1..=2)]
    preprocess: Vec<PathBuf>,
    /// The checkpoint to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn import_holden(args: &ImportArgs) -> anyhow::Result<()> {
    let arrays =
        manifold_model::npz::read(&args.network).map_err(|e| anyhow::anyhow!("{}: {}", e.path.display(), e.problem))?;
    let has = |path: &Path, key: &str| manifold_model::npz::read(path).is_ok_and(|a| a.contains_key(key));
    let (checkpoint, what) = if arrays.contains_key("L001_W") {
        let find = |key: &str, file: &str| {
            args.preprocess.iter().find(|p| has(p, key)).with_context(|| {
                format!("the footstepper needs {file} (the file with `{key}`) among the normalisation files")
            })
        };
        let (own, core) = (find("Wmean", "preprocess_footstepper.npz")?, find("Xmean", "preprocess_core.npz")?);
        (holden::import_footstepper(&args.network, own, core)?, "the released foot-contact network Γ")
    } else {
        if args.preprocess.len() != 1 {
            bail!("the CAE takes one normalisation file, preprocess_core.npz");
        }
        (holden::import_core(&args.network, &args.preprocess[0])?, "the released 2016 CAE")
    };
    checkpoint.write(&args.out)?;
    let count: usize = checkpoint.params.iter().map(|p| p.data.len()).sum();
    println!("wrote {}: {what}, {count} parameters, kernels reversed in time, original quirks", args.out.display());
    Ok(())
}

/// What `reconstruct` and `eval` share: the model, the corruption and the input's joint map.
#[derive(clap::Args)]
pub(crate) struct Using {
    /// A checkpoint (from `train` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// Corrupt the input first: dropout:RATE, missing-joint:JOINT or stepped:FRAMES.
    #[arg(long)]
    pub(crate) corrupt: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Joint map of the input: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
}

impl Using {
    /// The flags read first, so that a mistyped one is refused before the GPU and the model open.
    pub(crate) fn open(&self) -> anyhow::Result<(Gpu, Manifold, Option<Corruption>, SkeletonChoice)> {
        let (corruption, choice) = (self.corruption()?, SkeletonChoice::parse(&self.skeleton)?);
        let gpu = Gpu::new()?;
        let model = crate::load_model(&gpu, &self.model)?;
        Ok((gpu, model, corruption, choice))
    }

    pub(crate) fn corruption(&self) -> anyhow::Result<Option<Corruption>> {
        self.corrupt.as_deref().map(Corruption::parse).transpose().map_err(anyhow::Error::msg)
    }
}

#[derive(clap::Args)]
pub struct ReconstructArgs {
    #[command(flatten)]
    using: Using,
    #[arg(long)]
    input: PathBuf,
    /// The projected clip, on the input's own skeleton. With --corrupt the corrupted clip is written
    /// beside it as NAME.corrupted.bvh.
    #[arg(long)]
    output: PathBuf,
    /// Also write a filmstrip: input, (corrupted,) reconstruction.
    #[arg(long)]
    preview: Option<PathBuf>,
}

pub fn reconstruct(args: &ReconstructArgs) -> anyhow::Result<()> {
    let (gpu, model, corruption, choice) = args.using.open()?;
    let clip = crate::load_clip(&args.input, &choice, MODEL_FPS)?;
    let features = model.features(&clip);
    let cm = clip.binding.cm_per_unit();
    let input = match corruption {
        Some(c) => model.corrupt(&features.data, c, args.using.seed),
        None => features.data.clone(),
    };
    let output = model.reconstruct(&gpu, &input)?;
    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let write = |data: &[f32], path: &Path| -> anyhow::Result<()> {
        let motion = clip::to_motion(data, features.frame_time, features.placement, &target)?;
        bvh::write(&motion, path).with_context(|| format!("writing {}", path.display()))
    };
    write(&output, &args.output)?;
    let e = metrics::errors(&features.data, &output);
    println!(
        "wrote {}: mean joint error {:.2} cm (root-local), {:.2} cm (world)",
        args.output.display(),
        e.mpjpe * cm,
        e.mpjpe_world * cm
    );
    let mut clips = vec![("input", features.data.clone())];
    if corruption.is_some() {
        let path = args.output.with_extension("corrupted.bvh");
        write(&input, &path)?;
        let c = metrics::errors(&features.data, &input);
        println!("wrote {}: mean joint error {:.2} cm (root-local)", path.display(), c.mpjpe * cm);
        clips.push(("corrupted", input));
    }
    clips.push(("reconstruction", output));
    if let Some(path) = &args.preview {
        let views: Vec<_> = clips
            .iter()
            .map(|(name, data)| {
                manifold_view::ViewClip::from_features(name, data, features.frame_time, features.placement)
            })
            .collect();
        manifold_view::png::write(&views, manifold_view::png::Filmstrip::default(), path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
