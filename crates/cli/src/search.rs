//! `manifold index` and `manifold search`: the windows of a dataset described in hidden space, and
//! the nearest of them to a query clip (see `manifold_model::search`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_model::manifold::Manifold;
use manifold_model::search::{self, Index, Match};
use manifold_motion::clip::{Clip, MODEL_FPS};
use manifold_motion::dataset;
use manifold_motion::features::{Features, Placement};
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
    let searcher =
        Searcher { gpu: &gpu, manifold: &manifold, index: &index, skeleton: SkeletonChoice::parse(&args.skeleton)? };
    let queries = dataset::collect_inputs(&args.query)?;
    let mut answers = Vec::new();
    for path in &queries {
        answers.push(searcher.ask(path, args.k, args.others)?);
    }
    let json = report(&index, &answers);
    if let (Some(page), Some(first)) = (&args.html, answers.first()) {
        searcher.write_page(page, first)?;
    }
    if args.json {
        println!("{json}");
    } else {
        print(&json, args.k);
    }
    Ok(())
}

/// What answers queries: the model that describes them and the index it searches.
struct Searcher<'a> {
    gpu: &'a Gpu,
    manifold: &'a Manifold,
    index: &'a Index,
    skeleton: SkeletonChoice,
}

/// One query's nearest windows, its features, and how many of them share its labels.
struct Answer {
    path: PathBuf,
    features: Features,
    matches: Vec<Match>,
    /// `(content, style)` labels shared, where the query's name carries Bandai-Namco labels.
    hits: Option<(usize, usize)>,
    seconds: f64,
}

impl Searcher<'_> {
    /// The `k` nearest windows to a clip's first window (none of its own file's with `others`).
    fn ask(&self, path: &Path, k: usize, others: bool) -> anyhow::Result<Answer> {
        let clip = crate::load_clip(path, &self.skeleton, MODEL_FPS)?;
        let mut features = self.manifold.features(&clip);
        features.data.truncate(self.index.window * CHANNELS);
        let (h, _) = self.manifold.encode(self.gpu, &features.data)?;
        let q = search::descriptor(&h, self.manifold.model.config.hidden);
        let clock = Instant::now();
        let own: Vec<bool> = self.index.files.iter().map(|f| others && same_file(path, f)).collect();
        let matches: Vec<Match> = self.index.nearest_where(&q, k, |file| !own[file]);
        let seconds = clock.elapsed().as_secs_f64();
        let hits = path.to_str().and_then(bandai_labels).map(|(c, s)| {
            let labels = matches.iter().filter_map(|m| bandai_labels(&self.index.files[m.file]));
            labels.fold((0, 0), |(hc, hs), (mc, ms)| (hc + usize::from(c == mc), hs + usize::from(s == ms)))
        });
        Ok(Answer { path: path.to_path_buf(), features, matches, hits, seconds })
    }

    /// A page that plays the query beside its matches.
    fn write_page(&self, page: &Path, answer: &Answer) -> anyhow::Result<()> {
        let query = &answer.features;
        let mut clips =
            vec![manifold_view::ViewClip::from_features("query", &query.data, query.frame_time, query.placement)];
        for (k, m) in answer.matches.iter().enumerate() {
            let file = &self.index.files[m.file];
            let Ok(clip) = Clip::load(Path::new(file), &self.skeleton, MODEL_FPS) else {
                eprintln!("note: match {} ({file}) could not be loaded for the page", k + 1);
                continue;
            };
            let f = self.manifold.features(&clip);
            let (start, end) = (m.start.min(f.frames()), (m.start + self.index.window).min(f.frames()));
            let name = format!("{}. {file} from frame {} (distance {:.2})", k + 1, m.start, m.distance);
            let window = &f.data[start * CHANNELS..end * CHANNELS];
            clips.push(manifold_view::ViewClip::from_features(&name, window, f.frame_time, Placement::default()));
        }
        let (html, _) = manifold_view::html::page(&clips, "manifold search");
        manifold_motion::fsutil::write_atomic(page, html.as_bytes())
            .with_context(|| format!("writing {}", page.display()))
    }
}

fn report(index: &Index, answers: &[Answer]) -> serde_json::Value {
    let labelled: usize = answers.iter().filter(|a| a.hits.is_some()).map(|a| a.matches.len()).sum();
    let (content, style) = answers.iter().filter_map(|a| a.hits).fold((0, 0), |(c, s), (hc, hs)| (c + hc, s + hs));
    let precision = |hits: usize| (labelled > 0).then(|| hits as f64 / labelled as f64);
    let results: Vec<serde_json::Value> = answers
        .iter()
        .map(|a| {
            let rows: Vec<serde_json::Value> = a
                .matches
                .iter()
                .map(|m| serde_json::json!({"file": index.files[m.file], "start": m.start, "distance": m.distance}))
                .collect();
            serde_json::json!({"query": a.path.display().to_string(), "matches": rows})
        })
        .collect();
    serde_json::json!({
        "index_windows": index.len(),
        "queries": answers.len(),
        "query_seconds_mean": answers.iter().map(|a| a.seconds).sum::<f64>() / answers.len().max(1) as f64,
        "precision_content": precision(content),
        "precision_style": precision(style),
        "results": results,
    })
}

/// The report as text, from its JSON.
fn print(json: &serde_json::Value, k: usize) {
    for r in json["results"].as_array().into_iter().flatten() {
        println!("{}", r["query"].as_str().unwrap_or(""));
        for (n, m) in r["matches"].as_array().into_iter().flatten().enumerate() {
            println!(
                "  {}. {} from frame {} (distance {:.3})",
                n + 1,
                m["file"].as_str().unwrap_or(""),
                m["start"],
                m["distance"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    let queries = json["queries"].as_u64().unwrap_or(0);
    if let (Some(content), Some(style)) = (json["precision_content"].as_f64(), json["precision_style"].as_f64()) {
        println!(
            "top-{k} precision over {queries} queries: content {:.0} %, style {:.0} %",
            100.0 * content,
            100.0 * style
        );
    }
    println!(
        "{:.2} ms per query over {} windows",
        1e3 * json["query_seconds_mean"].as_f64().unwrap_or(f64::NAN),
        json["index_windows"]
    );
}
