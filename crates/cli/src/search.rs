//! `manifold index` and `manifold search`: the windows of a dataset described in hidden space, and
//! the nearest of them to a query clip (see `manifold_model::search`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_model::search::{self, Index, Match};
use manifold_motion::clip::{Clip, MODEL_FPS};
use manifold_motion::dataset;
use manifold_motion::features::Placement;
use manifold_motion::layout::CHANNELS;
use manifold_motion::retarget::SkeletonChoice;

use crate::progress;
use crate::style::eval::bandai_labels;

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
pub enum Split {
    All,
    Train,
    Validation,
}

#[derive(clap::Args)]
pub struct IndexArgs {
    /// A dataset from `manifold prepare`.
    data: PathBuf,
    /// The 2016 or 2015 CAE whose hidden units describe the windows.
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Which of the dataset's files to index (mirrored copies are left out).
    #[arg(long, value_enum, default_value = "all")]
    split: Split,
    /// Repeat every window this many times: an index of a library's size from a small set, for
    /// timing queries (`--replicate 58` makes 10⁵ windows of the locomotion's 1753).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    replicate: u32,
}

pub fn index(args: &IndexArgs) -> anyhow::Result<()> {
    let data = dataset::read(&args.data)?;
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &args.model)?;
    // Queries are described with the model's feature conventions; the windows must be too.
    manifold.check_conventions(&data, &args.data)?;
    let keep = |n: usize| {
        let validation = data.window_split[n] == 1;
        data.window_mirrored[n] == 0
            && match args.split {
                Split::All => true,
                Split::Train => !validation,
                Split::Validation => validation,
            }
    };
    let chosen: Vec<usize> = (0..data.len()).filter(|&n| keep(n)).collect();
    if chosen.is_empty() {
        bail!("{}: no windows in the {:?} split to index", args.data.display(), args.split);
    }
    let clock = Instant::now();
    let hidden = manifold.model.config.hidden;
    let bar = progress::bar(chosen.len() as u64, "windows");
    let mut raw = Vec::with_capacity(chosen.len() * 2 * hidden);
    manifold.encode_windows(&gpu, &data, &chosen, |_, h| {
        raw.extend(search::descriptor(h, hidden));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let files = data.files.iter().map(|f| f.path.clone()).collect();
    let copies = args.replicate as usize;
    let raw = raw.repeat(copies);
    let window_file = chosen.iter().map(|&n| data.window_file[n] as u32).collect::<Vec<_>>().repeat(copies);
    let window_start = chosen.iter().map(|&n| data.window_start[n].max(0) as u32).collect::<Vec<_>>().repeat(copies);
    let mut index = Index::new(2 * hidden, raw, window_file, window_start, files);
    index.window = data.window;
    index.model = args.model.display().to_string();
    index.write(&args.out)?;
    let seconds = clock.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {}: {} windows of {} frames, {} values each, {:.1} MB, in {seconds:.1} s",
        args.out.display(),
        index.len(),
        index.window,
        index.dim,
        bytes as f64 / 1e6
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct SearchArgs {
    /// An index from `manifold index`.
    #[arg(long)]
    index: PathBuf,
    /// Query clips: BVH files or folders; each is described by its first window.
    #[arg(long, required = true, num_args = 1..)]
    query: Vec<PathBuf>,
    #[arg(long, default_value_t = 5)]
    k: usize,
    /// The model that built the index; default: the one it records.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Leave out the windows of the query's own file (the index's file of the same name).
    #[arg(long)]
    others: bool,
    /// Joint map of the queries: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// A viewer page of the (first) query beside its matches.
    #[arg(long)]
    html: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

fn same_file(a: &Path, b: &str) -> bool {
    a.file_name().is_some_and(|n| Path::new(b).file_name() == Some(n))
}

pub fn run(args: &SearchArgs) -> anyhow::Result<()> {
    if args.k == 0 {
        bail!("--k must be at least 1");
    }
    let index = Index::read(&args.index)?;
    let model = args.model.clone().unwrap_or_else(|| PathBuf::from(&index.model));
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &model).with_context(|| {
        format!("{}: the model that describes the queries (give --model if it has moved)", args.index.display())
    })?;
    if 2 * manifold.model.config.hidden != index.dim {
        bail!(
            "{}: the index holds {} values per window; {} gives {}",
            args.index.display(),
            index.dim,
            model.display(),
            2 * manifold.model.config.hidden
        );
    }
    let skeleton = SkeletonChoice::parse(&args.skeleton)?;
    let queries = dataset::collect_inputs(&args.query)?;
    let mut results = Vec::new();
    let (mut content_hits, mut style_hits, mut labelled) = (0usize, 0usize, 0usize);
    let mut seconds = 0.0;
    let mut first_view = None;
    for path in &queries {
        let clip = crate::load_clip(path, &skeleton, MODEL_FPS)?;
        let mut f = manifold.features(&clip);
        f.data.truncate(index.window * CHANNELS);
        let (h, _) = manifold.encode(&gpu, &f.data)?;
        let q = search::descriptor(&h, manifold.model.config.hidden);
        let clock = Instant::now();
        let own: Vec<bool> = index.files.iter().map(|f| args.others && same_file(path, f)).collect();
        let matches: Vec<Match> = index.nearest_where(&q, args.k, |file| !own[file]);
        seconds += clock.elapsed().as_secs_f64();
        let labels = path.to_str().and_then(bandai_labels);
        let mut hits = (0, 0);
        let rows: Vec<serde_json::Value> = matches
            .iter()
            .map(|m| {
                let file = &index.files[m.file];
                if let (Some((c, s)), Some((mc, ms))) = (&labels, bandai_labels(file)) {
                    hits.0 += usize::from(*c == mc);
                    hits.1 += usize::from(*s == ms);
                }
                serde_json::json!({"file": file, "start": m.start, "distance": m.distance})
            })
            .collect();
        if labels.is_some() {
            labelled += matches.len();
            content_hits += hits.0;
            style_hits += hits.1;
        }
        if first_view.is_none() {
            first_view = Some((f.clone(), matches.clone()));
        }
        results.push(serde_json::json!({"query": path.display().to_string(), "matches": rows}));
    }
    let json = serde_json::json!({
        "index_windows": index.len(),
        "queries": queries.len(),
        "query_seconds_mean": seconds / queries.len().max(1) as f64,
        "precision_content": (labelled > 0).then(|| content_hits as f64 / labelled as f64),
        "precision_style": (labelled > 0).then(|| style_hits as f64 / labelled as f64),
        "results": results,
    });
    if let (Some(page), Some((query, matches))) = (&args.html, first_view) {
        let mut clips =
            vec![manifold_view::ViewClip::from_features("query", &query.data, query.frame_time, query.placement)];
        for (k, m) in matches.iter().enumerate() {
            let path = Path::new(&index.files[m.file]);
            let Ok(clip) = Clip::load(path, &skeleton, MODEL_FPS) else {
                eprintln!("note: match {} ({}) could not be loaded for the page", k + 1, path.display());
                continue;
            };
            let f = manifold.features(&clip);
            let (start, end) = (m.start.min(f.frames()), (m.start + index.window).min(f.frames()));
            let name =
                format!("{}. {} from frame {} (distance {:.2})", k + 1, index.files[m.file], m.start, m.distance);
            clips.push(manifold_view::ViewClip::from_features(
                &name,
                &f.data[start * CHANNELS..end * CHANNELS],
                f.frame_time,
                Placement::default(),
            ));
        }
        let (html, _) = manifold_view::html::page(&clips, "manifold search");
        manifold_motion::fsutil::write_atomic(page, html.as_bytes())
            .with_context(|| format!("writing {}", page.display()))?;
    }
    if args.json {
        println!("{json}");
        return Ok(());
    }
    for r in &results {
        println!("{}", r["query"].as_str().unwrap_or(""));
        for (k, m) in r["matches"].as_array().into_iter().flatten().enumerate() {
            println!(
                "  {}. {} from frame {} (distance {:.3})",
                k + 1,
                m["file"].as_str().unwrap_or(""),
                m["start"],
                m["distance"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    if labelled > 0 {
        println!(
            "top-{} precision over {} queries: content {:.0} %, style {:.0} %",
            args.k,
            queries.len(),
            100.0 * content_hits as f64 / labelled as f64,
            100.0 * style_hits as f64 / labelled as f64
        );
    }
    println!("{:.2} ms per query over {} windows", 1e3 * seconds / queries.len().max(1) as f64, index.len());
    Ok(())
}
