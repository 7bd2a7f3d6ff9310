//! `manifold style`: one clip's content in another's style (spec §1.11); `style-eval` in [`eval`].

pub mod eval;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_core::ops::gram::GramScale;
use manifold_editor::style::{self, GramOf, Init, Options, Transfer};
use manifold_editor::{Decoder, EditGraph};
use manifold_model::manifold::Manifold;
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::features::Features;
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, metrics};

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum InitArg {
    /// The content's own hidden units.
    Content,
    /// The original's: encoded uniform noise (deterministic in --seed).
    Noise,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum QuirksArg {
    /// The Gram divided by the hidden frames, so clips of different lengths compare.
    Corrected,
    /// The original's unnormalised Gram (and the mean of the second pass's terms).
    Original,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum GramOfArg {
    /// The Gram of the written motion, encoded again: G(Φ(V(H))).
    Motion,
    /// The Gram of the optimised hidden units, G(H), as the original.
    Hidden,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum SecondPassArg {
    /// Foot sliding, bone lengths and the trajectory, with the style term held.
    HoldStyle,
    /// Foot sliding, bone lengths and the trajectory alone.
    Plain,
}

/// The options both commands share.
#[derive(clap::Args, Clone)]
pub struct Transferring {
    /// A 2016 CAE checkpoint (from `train cae` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// w: the style term weighs w / (1 + w) and the content term 1 / (1 + w).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    style_weight: f32,
    /// Iterations of the style pass.
    #[arg(long, default_value_t = 250)]
    iterations: usize,
    /// Iterations of the second pass: foot sliding, bone lengths and the rescaled trajectory.
    #[arg(long, default_value_t = 100)]
    constraint_iterations: usize,
    #[arg(long, value_enum, default_value = "content")]
    init: InitArg,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_enum, default_value = "corrected")]
    quirks: QuirksArg,
    /// What the style term takes the Gram of: the motion the pass writes (encoded again), or the
    /// hidden units it moves (the original's; the default with --quirks original).
    #[arg(long, value_enum)]
    gram_of: Option<GramOfArg>,
    /// The second pass: the constraints alone (the original's; the default with --quirks
    /// original), or the constraints with the first pass's style term held.
    #[arg(long, value_enum)]
    second_pass: Option<SecondPassArg>,
    /// Joint map of the inputs: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
}

impl Transferring {
    fn options(&self) -> anyhow::Result<Options> {
        if !(self.style_weight.is_finite() && self.style_weight >= 0.0) {
            bail!("--style-weight {} must be a number ≥ 0", self.style_weight);
        }
        Ok(Options {
            style_weight: self.style_weight,
            iterations: self.iterations,
            constraint_iterations: self.constraint_iterations,
            init: match self.init {
                InitArg::Content => Init::Content,
                InitArg::Noise => Init::Noise(self.seed),
            },
            scale: match self.quirks {
                QuirksArg::Corrected => GramScale::PerFrame,
                QuirksArg::Original => GramScale::Sum,
            },
            gram_of: match (self.gram_of, self.quirks) {
                (Some(GramOfArg::Motion), _) | (None, QuirksArg::Corrected) => GramOf::Motion,
                (Some(GramOfArg::Hidden), _) | (None, QuirksArg::Original) => GramOf::Hidden,
            },
            hold_style: match (self.second_pass, self.quirks) {
                (Some(SecondPassArg::HoldStyle), _) | (None, QuirksArg::Corrected) => true,
                (Some(SecondPassArg::Plain), _) | (None, QuirksArg::Original) => false,
            },
        })
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// The clip whose motion to keep.
    #[arg(long)]
    content: PathBuf,
    /// The clip whose style to take.
    #[arg(long)]
    style: PathBuf,
    /// The result, on the content's skeleton.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    transferring: Transferring,
    /// A filmstrip PNG: content, style pass, result.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// A clip's features at 60 fps, refused by name when one editing pass cannot hold it.
fn load(path: &Path, skeleton: &SkeletonChoice, manifold: &Manifold, max: usize) -> anyhow::Result<(Clip, Features)> {
    let clip = crate::load_clip(path, skeleton, MODEL_FPS)?;
    let features = manifold.features(&clip);
    if features.frames() > max {
        bail!(
            "{}: {} frames at 60 fps; one style pass holds {max} on this device: cut the clip shorter",
            path.display(),
            features.frames()
        );
    }
    Ok((clip, features))
}

/// The measurements `style` prints and `style-eval` collects, as JSON.
fn measured(transfer: &Transfer, content: &Features, cm: f64) -> serde_json::Value {
    serde_json::json!({
        "gram_distance_to_style": transfer.gram_distance,
        "optimised_gram_distance_to_style": transfer.optimised_gram_distance,
        "style_pass_gram_distance_to_style": transfer.styled_gram_distance,
        "content_gram_distance_to_style": transfer.content_gram_distance,
        "content_distance": transfer.content_distance,
        "style_clip_content_distance": transfer.style_content_distance,
        "speed_ratio": transfer.speed_ratio,
        "foot_skate_content_cm": metrics::foot_skate(&content.data, &content.data) * cm,
        "foot_skate_style_pass_cm": metrics::foot_skate(&content.data, &transfer.styled) * cm,
        "foot_skate_cm": metrics::foot_skate(&content.data, &transfer.motion) * cm,
        "style_seconds": transfer.seconds[0],
        "constraint_seconds": transfer.seconds[1],
    })
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let t = &args.transferring;
    let options = t.options()?;
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &t.model)?;
    let decoder = Decoder::of(&gpu, &manifold.model)?.fold();
    let max = EditGraph::max_frames(&gpu, manifold.model.config.hidden);
    let skeleton = SkeletonChoice::parse(&t.skeleton)?;
    let (clip, content) = load(&args.content, &skeleton, &manifold, max)?;
    let (_, style) = load(&args.style, &skeleton, &manifold, max)?;
    let transfer = style::transfer(&gpu, &manifold, &decoder, &content.data, &style.data, options)?;

    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let motion = clip::to_motion(&transfer.motion, content.frame_time, content.placement, &target)?;
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(p) = &args.preview {
        let clips =
            [("content", content.data.as_slice()), ("style pass", &transfer.styled), ("result", &transfer.motion)];
        manifold_view::png::write_features(p, &clips, content.frame_time, content.placement)?;
    }
    let cm = clip.binding.cm_per_unit();
    let mut json = measured(&transfer, &content, cm);
    json["out"] = args.out.display().to_string().into();
    json["frames"] = content.frames().into();
    json["iterations"] = [options.iterations, options.constraint_iterations].into();
    if args.json {
        println!("{json}");
        return Ok(());
    }
    let n = |key: &str| json[key].as_f64().unwrap_or(f64::NAN);
    println!(
        "wrote {}: {} frames, {} + {} iterations in {:.2} + {:.2} s",
        args.out.display(),
        content.frames(),
        options.iterations,
        options.constraint_iterations,
        transfer.seconds[0],
        transfer.seconds[1]
    );
    println!(
        "  style       Gram distance to the style {:.3e} (the content's own {:.3e})",
        n("gram_distance_to_style"),
        n("content_gram_distance_to_style")
    );
    println!(
        "  content     distance to the content {:.3e} (the style clip's own {:.3e})",
        n("content_distance"),
        n("style_clip_content_distance")
    );
    println!(
        "  foot skate  {:.3} cm per contact frame (the content's {:.3}, after the style pass {:.3}); speed × {:.2}",
        n("foot_skate_cm"),
        n("foot_skate_content_cm"),
        n("foot_skate_style_pass_cm"),
        n("speed_ratio")
    );
    Ok(())
}
