//! `manifold style`: one clip's content in another's style (spec §1.11), and `manifold style-eval`:
//! the nearest-centroid style classifier's accuracy on validation captures, then the share of
//! transfers it assigns to their target style.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_core::ops::gram::GramScale;
use manifold_editor::style::{self, Centroids, GramOf, Init, Options, Transfer};
use manifold_editor::{Decoder, EditGraph};
use manifold_model::manifold::Manifold;
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::features::Features;
use manifold_motion::layout::CHANNELS;
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, dataset, metrics};

use crate::progress;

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

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A dataset from `manifold prepare` of Bandai-Namco captures (its file names give the labels
    /// `dataset-2_CONTENT_STYLE_NNN.bvh`): centroids from its training files, accuracy on its
    /// validation files, transfers between its validation files (a training file where the
    /// validation files have none of a content and style).
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    transferring: Transferring,
    /// Frames of each clip classified and transferred (from its start).
    #[arg(long, default_value_t = 480)]
    frames: usize,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// `(content, style)` from a Bandai-Namco file name, `dataset-2_walk-turn-left_elderly_003.bvh`.
pub fn bandai_labels(path: &str) -> Option<(String, String)> {
    let stem = Path::new(path).file_stem()?.to_str()?;
    let parts: Vec<&str> = stem.split('_').collect();
    match parts.as_slice() {
        [_, content, style, number] if number.chars().all(|c| c.is_ascii_digit()) => {
            Some((content.to_string(), style.to_string()))
        }
        _ => None,
    }
}

/// The per-frame Gram of each unmirrored window of `data` whose file `keep` accepts, as
/// `(file index, Gram)`.
fn window_grams(
    gpu: &Gpu,
    manifold: &Manifold,
    data: &dataset::Dataset,
    keep: impl Fn(usize) -> bool,
) -> anyhow::Result<Vec<(usize, Vec<f32>)>> {
    let hidden = manifold.model.config.hidden;
    let chosen: Vec<usize> =
        (0..data.len()).filter(|&n| data.window_mirrored[n] == 0 && keep(data.window_file[n] as usize)).collect();
    let bar = progress::bar(chosen.len() as u64, "windows");
    let mut out = Vec::new();
    manifold.encode_windows(gpu, data, &chosen, |n, h| {
        out.push((data.window_file[n] as usize, style::gram(h, hidden, GramScale::PerFrame)));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    Ok(out)
}

pub fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    let t = &args.transferring;
    let options = t.options()?;
    let data = dataset::read(&args.data)?;
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &t.model)?;
    let decoder = Decoder::of(&gpu, &manifold.model)?.fold();
    manifold.check_conventions(&data, &args.data)?;
    let labels: Vec<Option<(String, String)>> = data.files.iter().map(|f| bandai_labels(&f.path)).collect();
    if labels.iter().all(Option::is_none) {
        bail!("{}: no file name is a Bandai-Namco capture's (dataset-2_CONTENT_STYLE_NNN.bvh)", args.data.display());
    }
    let training = |i: usize| labels[i].is_some() && !data.files[i].validation;
    let grams = window_grams(&gpu, &manifold, &data, training)?;
    let style_of = |i: usize| labels[i].as_ref().map_or("", |(_, s)| s.as_str());
    let centroids = Centroids::fit(grams.iter().map(|(f, g)| (style_of(*f), g.as_slice())));

    // Accuracy on whole validation captures, each encoded as one clip.
    let skeleton = SkeletonChoice::parse(&t.skeleton)?;
    let max = EditGraph::max_frames(&gpu, manifold.model.config.hidden).min(args.frames.max(2));
    let validation: Vec<usize> =
        (0..data.files.len()).filter(|&i| labels[i].is_some() && data.files[i].validation).collect();
    if validation.is_empty() {
        bail!("{}: no validation captures; prepare it with --validation above 0", args.data.display());
    }
    let classify = |features: &[f32]| -> anyhow::Result<String> {
        let (h, _) = manifold.encode(&gpu, features)?;
        let g = style::gram(&h, manifold.model.config.hidden, GramScale::PerFrame);
        Ok(centroids.classify(&g).0.to_string())
    };
    // A capture's clip, its first `max` frames of features, and the style the classifier gives it.
    let capture = |i: usize| -> anyhow::Result<(Clip, Features, String)> {
        let path = Path::new(&data.files[i].path);
        let clip = Clip::load(path, &skeleton, MODEL_FPS)?;
        let mut f = manifold.features(&clip);
        f.data.truncate(max * CHANNELS);
        let class = classify(&f.data)?;
        Ok((clip, f, class))
    };
    let bar = progress::bar(validation.len() as u64, "captures");
    let mut confusion: Vec<(String, String)> = Vec::new();
    let mut loaded = std::collections::BTreeMap::new();
    for &i in &validation {
        let c = capture(i)?;
        confusion.push((style_of(i).to_string(), c.2.clone()));
        loaded.insert(i, c);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let accuracy_of = |pairs: &[(String, String)], label: Option<&str>| {
        let chosen: Vec<_> = pairs.iter().filter(|(want, _)| label.is_none_or(|l| want == l)).collect();
        (chosen.iter().filter(|(want, got)| want == got).count(), chosen.len())
    };

    // Transfers: each content type's first normal capture into every other style, the style taken
    // from that content type's first capture of it; validation captures first, a training capture
    // where the validation files have none (the JSON says which).
    let labelled: Vec<usize> = (0..data.files.len()).filter(|&i| labels[i].is_some()).collect();
    let first = |content: &str, style: &str| {
        let of = |i: &usize| labels[*i].as_ref().is_some_and(|(c, s)| c == content && s == style);
        let valid = validation.iter().copied().find(|i| of(i));
        valid.or_else(|| labelled.iter().copied().find(|i| of(i)))
    };
    let mut contents: Vec<String> =
        labelled.iter().filter_map(|&i| labels[i].as_ref().map(|(c, _)| c.clone())).collect();
    contents.sort();
    contents.dedup();
    let mut pairs = Vec::new();
    for content in &contents {
        for target in centroids.labels.iter().filter(|s| *s != "normal") {
            if let (Some(c), Some(s)) = (first(content, "normal"), first(content, target)) {
                pairs.push((content.clone(), target.clone(), c, s));
            }
        }
    }
    for &(_, _, c, s) in &pairs {
        for i in [c, s] {
            if let std::collections::btree_map::Entry::Vacant(e) = loaded.entry(i) {
                e.insert(capture(i)?);
            }
        }
    }
    let bar = progress::bar(pairs.len() as u64, "transfers");
    let mut transfers = Vec::new();
    let mut landed: Vec<(String, String)> = Vec::new();
    for (content, target, c, s) in &pairs {
        let (clip, cf, content_class) = &loaded[c];
        let sf = &loaded[s].1;
        let transfer = style::transfer(&gpu, &manifold, &decoder, &cf.data, &sf.data, options)?;
        let got = classify(&transfer.motion)?;
        let got_styled = classify(&transfer.styled)?;
        let mut json = measured(&transfer, cf, clip.binding.cm_per_unit());
        json["content"] = data.files[*c].path.clone().into();
        json["style"] = data.files[*s].path.clone().into();
        json["content_validation"] = data.files[*c].validation.into();
        json["style_validation"] = data.files[*s].validation.into();
        json["target"] = target.clone().into();
        json["classified"] = got.clone().into();
        json["style_pass_classified"] = got_styled.into();
        json["content_classified"] = content_class.clone().into();
        bar.set_message(format!("{content} → {target}: {got}"));
        bar.inc(1);
        landed.push((target.clone(), got));
        transfers.push(json);
    }
    bar.finish_and_clear();

    let per_style: Vec<serde_json::Value> = centroids
        .labels
        .iter()
        .map(|l| {
            let (right, n) = accuracy_of(&confusion, Some(l));
            let (to, m) = accuracy_of(&landed, Some(l));
            serde_json::json!({"style": l, "validation_correct": right, "validation_captures": n,
                "transfers_landed": to, "transfers": m})
        })
        .collect();
    let (right, n) = accuracy_of(&confusion, None);
    let (to, m) = accuracy_of(&landed, None);
    let skate: Vec<f64> = transfers.iter().filter_map(|j| j["foot_skate_cm"].as_f64()).collect();
    let json = serde_json::json!({
        "training_windows": grams.len(),
        "validation_accuracy": right as f64 / n.max(1) as f64,
        "validation_captures": n,
        "transfer_share_on_target": to as f64 / m.max(1) as f64,
        "transfers": m,
        "foot_skate_cm_mean": skate.iter().sum::<f64>() / skate.len().max(1) as f64,
        "foot_skate_cm_max": skate.iter().copied().fold(0.0, f64::max),
        "per_style": per_style,
        "pairs": transfers,
    });
    if args.json {
        println!("{json}");
        return Ok(());
    }
    println!(
        "nearest style centroid over {} training windows: {right}/{n} validation captures ({:.0} %)",
        grams.len(),
        100.0 * right as f64 / n.max(1) as f64
    );
    println!("transfers on their target style: {to}/{m} ({:.0} %)", 100.0 * to as f64 / m.max(1) as f64);
    println!("{:<10} {:>12} {:>12}", "style", "validation", "transfers");
    for s in &per_style {
        println!(
            "{:<10} {:>12} {:>12}",
            s["style"].as_str().unwrap_or(""),
            format!("{}/{}", s["validation_correct"], s["validation_captures"]),
            format!("{}/{}", s["transfers_landed"], s["transfers"])
        );
    }
    println!(
        "foot skate after the second pass: {:.3} cm per contact frame on average, {:.3} at most",
        json["foot_skate_cm_mean"].as_f64().unwrap_or(f64::NAN),
        json["foot_skate_cm_max"].as_f64().unwrap_or(f64::NAN)
    );
    Ok(())
}
