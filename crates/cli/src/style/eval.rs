//! `manifold style-eval`: the nearest-centroid style classifier's accuracy on validation captures,
//! then the share of transfers it assigns to their target style.

use std::collections::BTreeMap;
use std::collections::btree_map::Entry;
use std::path::{Path, PathBuf};

use anyhow::bail;
use manifold_core::Gpu;
use manifold_core::ops::gram::GramScale;
use manifold_editor::decoder::Folded;
use manifold_editor::style::{self, Centroids, Options};
use manifold_editor::{Decoder, EditGraph};
use manifold_model::manifold::Manifold;
use manifold_motion::clip::{Clip, MODEL_FPS};
use manifold_motion::dataset;
use manifold_motion::dataset::Dataset;
use manifold_motion::features::Features;
use manifold_motion::layout::CHANNELS;
use manifold_motion::retarget::SkeletonChoice;

use super::{Transferring, measured};
use crate::progress;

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

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let t = &args.transferring;
    let options = t.options()?;
    let skeleton = SkeletonChoice::parse(&t.skeleton)?;
    let data = dataset::read(&args.data)?;
    let labels = Labels::of(&data, &args.data)?;
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &t.model)?;
    let decoder = Decoder::of(&gpu, &manifold.model)?.fold();
    manifold.check_conventions(&data, &args.data)?;

    let grams = window_grams(&gpu, &manifold, &data, |i| labels.of[i].is_some() && !data.files[i].validation)?;
    let centroids = Centroids::fit(grams.iter().map(|(f, g)| (labels.style(*f), g.as_slice())));
    let max = EditGraph::max_frames(&gpu, manifold.model.config.hidden).min(args.frames.max(2));
    let judge = Judge { gpu: &gpu, manifold: &manifold, centroids, skeleton, max };

    let (confusion, mut loaded) = classify_validation(&judge, &data, &labels)?;
    let pairs = pairs(&labels, &judge.centroids);
    for i in pairs.iter().flat_map(|p| [p.content_file, p.style_file]) {
        if let Entry::Vacant(e) = loaded.entry(i) {
            e.insert(judge.capture(&data.files[i].path)?);
        }
    }
    let (transfers, landed) = transfer_all(&judge, &decoder, &data, &pairs, &loaded, options)?;
    let json = report(&judge.centroids, grams.len(), &confusion, &landed, transfers);
    if args.json {
        println!("{json}");
    } else {
        print(&json);
    }
    Ok(())
}

/// The Bandai-Namco labels of a dataset's files, and its validation captures among them.
struct Labels {
    of: Vec<Option<(String, String)>>,
    validation: Vec<usize>,
}

impl Labels {
    /// Refused where no file is a Bandai-Namco capture, or none of them is held for validation.
    fn of(data: &Dataset, path: &Path) -> anyhow::Result<Labels> {
        let of: Vec<_> = data.files.iter().map(|f| bandai_labels(&f.path)).collect();
        if of.iter().all(Option::is_none) {
            bail!("{}: no file name is a Bandai-Namco capture's (dataset-2_CONTENT_STYLE_NNN.bvh)", path.display());
        }
        let validation: Vec<usize> =
            (0..data.files.len()).filter(|&i| of[i].is_some() && data.files[i].validation).collect();
        if validation.is_empty() {
            bail!("{}: no validation captures; prepare it with --validation above 0", path.display());
        }
        Ok(Labels { of, validation })
    }

    fn style(&self, file: usize) -> &str {
        self.of[file].as_ref().map_or("", |(_, s)| s.as_str())
    }

    fn is(&self, file: usize, content: &str, style: &str) -> bool {
        self.of[file].as_ref().is_some_and(|(c, s)| c == content && s == style)
    }

    /// A content type's first capture in a style: a validation capture first, then any.
    fn first(&self, content: &str, style: &str) -> Option<usize> {
        let valid = self.validation.iter().copied().find(|&i| self.is(i, content, style));
        valid.or_else(|| (0..self.of.len()).find(|&i| self.is(i, content, style)))
    }
}

/// The per-frame Gram of each unmirrored window of `data` whose file `keep` accepts, as
/// `(file index, Gram)`.
fn window_grams(
    gpu: &Gpu,
    manifold: &Manifold,
    data: &Dataset,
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

/// What classifies a clip: the model, the style centroids, and how the captures are read.
struct Judge<'a> {
    gpu: &'a Gpu,
    manifold: &'a Manifold,
    centroids: Centroids,
    skeleton: SkeletonChoice,
    /// Frames of each capture kept, from its start.
    max: usize,
}

/// A capture read for the classifier: its clip, its first frames of features, and its class.
struct Capture {
    clip: Clip,
    features: Features,
    class: String,
}

impl Judge<'_> {
    /// The nearest centroid to the per-frame Gram of `features`' encoding.
    fn classify(&self, features: &[f32]) -> anyhow::Result<String> {
        let (h, _) = self.manifold.encode(self.gpu, features)?;
        let g = style::gram(&h, self.manifold.model.config.hidden, GramScale::PerFrame);
        Ok(self.centroids.classify(&g).0.to_string())
    }

    /// A capture, encoded whole as one clip (its first `max` frames).
    fn capture(&self, path: &str) -> anyhow::Result<Capture> {
        let clip = Clip::load(Path::new(path), &self.skeleton, MODEL_FPS)?;
        let mut features = self.manifold.features(&clip);
        features.data.truncate(self.max * CHANNELS);
        let class = self.classify(&features.data)?;
        Ok(Capture { clip, features, class })
    }
}

/// `(labelled style, classified style)` of every validation capture, and the captures read.
type Confusion = Vec<(String, String)>;

fn classify_validation(
    judge: &Judge,
    data: &Dataset,
    labels: &Labels,
) -> anyhow::Result<(Confusion, BTreeMap<usize, Capture>)> {
    let bar = progress::bar(labels.validation.len() as u64, "captures");
    let mut confusion = Vec::new();
    let mut loaded = BTreeMap::new();
    for &i in &labels.validation {
        let capture = judge.capture(&data.files[i].path)?;
        confusion.push((labels.style(i).to_string(), capture.class.clone()));
        loaded.insert(i, capture);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((confusion, loaded))
}

/// One transfer to make: a content type's normal capture into a target style, taken from the same
/// content type's capture in it.
struct Pair {
    content: String,
    target: String,
    content_file: usize,
    style_file: usize,
}

/// Each content type's first normal capture into every other style the centroids know, the style
/// from that content type's first capture of it; validation captures first, a training capture
/// where the validation files have none (the JSON says which).
fn pairs(labels: &Labels, centroids: &Centroids) -> Vec<Pair> {
    let mut contents: Vec<&str> = labels.of.iter().flatten().map(|(c, _)| c.as_str()).collect();
    contents.sort();
    contents.dedup();
    let mut pairs = Vec::new();
    for content in contents {
        for target in centroids.labels.iter().filter(|s| *s != "normal") {
            if let (Some(c), Some(s)) = (labels.first(content, "normal"), labels.first(content, target)) {
                pairs.push(Pair {
                    content: content.to_string(),
                    target: target.clone(),
                    content_file: c,
                    style_file: s,
                });
            }
        }
    }
    pairs
}

/// Every pair's transfer measured and classified, as JSON, and `(target, classified)` of each.
fn transfer_all(
    judge: &Judge,
    decoder: &Folded,
    data: &Dataset,
    pairs: &[Pair],
    loaded: &BTreeMap<usize, Capture>,
    options: Options,
) -> anyhow::Result<(Vec<serde_json::Value>, Confusion)> {
    let bar = progress::bar(pairs.len() as u64, "transfers");
    let mut transfers = Vec::new();
    let mut landed = Vec::new();
    for pair in pairs {
        let (content, style_clip) = (&loaded[&pair.content_file], &loaded[&pair.style_file]);
        let transfer = style::transfer(
            judge.gpu,
            judge.manifold,
            decoder,
            &content.features.data,
            &style_clip.features.data,
            options,
        )?;
        let got = judge.classify(&transfer.motion)?;
        let mut json = measured(&transfer, &content.features, content.clip.binding.cm_per_unit());
        let (c, s) = (&data.files[pair.content_file], &data.files[pair.style_file]);
        json["content"] = c.path.clone().into();
        json["style"] = s.path.clone().into();
        json["content_validation"] = c.validation.into();
        json["style_validation"] = s.validation.into();
        json["target"] = pair.target.clone().into();
        json["classified"] = got.clone().into();
        json["style_pass_classified"] = judge.classify(&transfer.styled)?.into();
        json["content_classified"] = content.class.clone().into();
        bar.set_message(format!("{} → {}: {got}", pair.content, pair.target));
        bar.inc(1);
        landed.push((pair.target.clone(), got));
        transfers.push(json);
    }
    bar.finish_and_clear();
    Ok((transfers, landed))
}

/// `(right, all)` among `(wanted, got)` pairs, of those that wanted `label` or of all.
fn tally(pairs: &[(String, String)], label: Option<&str>) -> (usize, usize) {
    let chosen: Vec<_> = pairs.iter().filter(|(want, _)| label.is_none_or(|l| want == l)).collect();
    (chosen.iter().filter(|(want, got)| want == got).count(), chosen.len())
}

fn report(
    centroids: &Centroids,
    training_windows: usize,
    confusion: &[(String, String)],
    landed: &[(String, String)],
    transfers: Vec<serde_json::Value>,
) -> serde_json::Value {
    let per_style: Vec<serde_json::Value> = centroids
        .labels
        .iter()
        .map(|l| {
            let (right, n) = tally(confusion, Some(l));
            let (to, m) = tally(landed, Some(l));
            serde_json::json!({"style": l, "validation_correct": right, "validation_captures": n,
                "transfers_landed": to, "transfers": m})
        })
        .collect();
    let (right, n) = tally(confusion, None);
    let (to, m) = tally(landed, None);
    let skate: Vec<f64> = transfers.iter().filter_map(|j| j["foot_skate_cm"].as_f64()).collect();
    serde_json::json!({
        "training_windows": training_windows,
        "validation_correct": right,
        "validation_accuracy": right as f64 / n.max(1) as f64,
        "validation_captures": n,
        "transfers_landed": to,
        "transfer_share_on_target": to as f64 / m.max(1) as f64,
        "transfers": m,
        "foot_skate_cm_mean": skate.iter().sum::<f64>() / skate.len().max(1) as f64,
        "foot_skate_cm_max": skate.iter().copied().fold(0.0, f64::max),
        "per_style": per_style,
        "pairs": transfers,
    })
}

/// The report as text, from its JSON.
fn print(json: &serde_json::Value) {
    let count = |key: &str| json[key].as_u64().unwrap_or(0);
    let share = |part: u64, all: u64| 100.0 * part as f64 / all.max(1) as f64;
    let (right, n) = (count("validation_correct"), count("validation_captures"));
    let (to, m) = (count("transfers_landed"), count("transfers"));
    println!(
        "nearest style centroid over {} training windows: {right}/{n} validation captures ({:.0} %)",
        count("training_windows"),
        share(right, n)
    );
    println!("transfers on their target style: {to}/{m} ({:.0} %)", share(to, m));
    println!("{:<10} {:>12} {:>12}", "style", "validation", "transfers");
    for s in json["per_style"].as_array().into_iter().flatten() {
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
}
