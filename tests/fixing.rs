//! The manifold's other uses as a user runs them, on real captures through the released CAE:
//! `manifold style` (both passes) and `style-eval`, `manifold fix` and `eval --corrupt … --fix` against a plain
//! baseline, and what a broken capture still knows (`fill`).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use manifold_editor::fill;
use manifold_motion::layout::{self, CHANNELS};

#[path = "support/shared.rs"]
mod shared;

#[path = "support/cli.rs"]
mod cli;
use cli::{manifold, scratch, text};

/// The released CAE as a checkpoint, imported once per run; `None` without the shared data.
fn released(test: &str) -> Option<&'static Path> {
    static MODEL: OnceLock<Option<PathBuf>> = OnceLock::new();
    let network = shared::shared_file(test, "data/holden-release/network_core.npz")?;
    let model = MODEL.get_or_init(|| {
        let preprocess = network.with_file_name("preprocess_core.npz");
        let out = scratch("released").join("cae.safetensors");
        let run = manifold(&["import-holden", s(&network), s(&preprocess), "--out", s(&out)]);
        assert!(run.status.success(), "import-holden: {}", text(&run.stderr));
        Some(out)
    });
    model.as_deref()
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn json(bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(bytes).unwrap_or_else(|e| panic!("not JSON ({e}): {}", text(bytes)))
}

#[test]
fn interpolation_fills_only_what_was_lost() {
    let frames = 9;
    let data: Vec<f32> = (0..frames * CHANNELS).map(|i| (i / CHANNELS) as f32 * 2.0 + (i % CHANNELS) as f32).collect();
    // Frames 1..=3 and 8 lost in channel 5; channel 6 lost everywhere; frame 0 lost in channel 7.
    let mut mask = vec![1.0f32; data.len()];
    for t in [1, 2, 3, 8] {
        mask[t * CHANNELS + 5] = 0.0;
    }
    (0..frames).for_each(|t| mask[t * CHANNELS + 6] = 0.0);
    mask[7] = 0.0;
    let mut broken = data.clone();
    for (v, m) in broken.iter_mut().zip(&mask) {
        if *m == 0.0 {
            *v = -100.0;
        }
    }
    let out = fill::interpolate(&broken, &mask);
    let at = |t: usize, c: usize| out[t * CHANNELS + c];
    // Channel 5 is linear in t, so interpolation between frames 0 and 4 gives it back exactly.
    for t in 1..=3 {
        assert_eq!(at(t, 5), data[t * CHANNELS + 5], "frame {t}");
    }
    assert_eq!(at(8, 5), data[7 * CHANNELS + 5], "held from the last known frame");
    assert_eq!(at(0, 7), data[CHANNELS + 7], "held from the first known frame");
    assert!((0..frames).all(|t| at(t, 6) == -100.0), "a channel with nothing known keeps what it has");
    let kept = (0..data.len()).filter(|&i| mask[i] == 1.0);
    assert!(kept.clone().all(|i| out[i] == broken[i]), "a known value is never changed");

    // Held frames: a frame equal to the one before is lost; the first never is.
    let held: Vec<f32> = (0..frames).flat_map(|t| data[(t / 3 * 3) * CHANNELS..][..CHANNELS].to_vec()).collect();
    let mask = fill::held_frames(&held);
    let lost: Vec<usize> = (0..frames).filter(|&t| mask[t * CHANNELS] == 0.0).collect();
    assert_eq!(lost, [1, 2, 4, 5, 7, 8]);
    let joint = fill::without_joints(vec![1.0; data.len()], &[3]);
    assert_eq!(joint.iter().filter(|&&m| m == 0.0).count(), 3 * frames);
    assert!((0..frames).all(|t| joint[t * CHANNELS..][layout::joint(3)].iter().all(|&m| m == 0.0)));
}

/// `eval --corrupt … --fix` on two held-out captures: for held frames and a missing joint, the fix
/// (told what was lost) beats the projection alone and the plain baseline (interpolation over the
/// lost values) on joint error, and fills the missing joint far better than its mean position.
#[test]
fn fixing_beats_the_plain_baseline_on_held_frames_and_a_missing_joint() {
    let test = "fixing::fixing_beats_the_plain_baseline_on_held_frames_and_a_missing_joint";
    let Some(model) = released(test) else { return };
    let folder = shared::shared_dir(test, "data/bandai-namco-2").unwrap();
    let dir = scratch("fix-eval");
    for name in ["dataset-2_walk_normal_001", "dataset-2_run_elderly_003"] {
        std::os::unix::fs::symlink(folder.join(format!("{name}.bvh")), dir.join(format!("{name}.bvh"))).unwrap();
    }
    for corruption in ["stepped:12", "missing-joint:LeftHand"] {
        let run = manifold(&["eval", "--model", s(model), "--corrupt", corruption, "--fix", "--json", s(&dir)]);
        assert!(run.status.success(), "{corruption}: {}", text(&run.stderr));
        let m = &json(&run.stdout)["methods"];
        let e = |method: &str, key: &str| m[method][key].as_f64().unwrap_or_else(|| panic!("{method}.{key}: {m}"));
        eprintln!("{corruption}: {m}");
        for other in ["corrupted", "baseline", "projected"] {
            assert!(e("fixed", "mpjpe_cm") < e(other, "mpjpe_cm"), "{corruption}: fixed against {other}: {m}");
        }
        if corruption.starts_with("missing") {
            assert!(e("fixed", "joint_error_cm") < 0.5 * e("baseline", "joint_error_cm"), "{m}");
        }
    }
}

/// `manifold style` on two real captures: the result's Gram is nearer the style's than the
/// content's own is, its hidden units nearer the content's than the style clip's are, its feet do
/// not skate, and the same command writes the same bytes.
#[test]
fn style_moves_towards_the_style_keeps_the_content_and_repeats_bit_for_bit() {
    let test = "fixing::style_moves_towards_the_style_keeps_the_content_and_repeats_bit_for_bit";
    let Some(model) = released(test) else { return };
    let folder = shared::shared_dir(test, "data/bandai-namco-2").unwrap();
    let (content, style) =
        (folder.join("dataset-2_walk_normal_001.bvh"), folder.join("dataset-2_walk_elderly_002.bvh"));
    let dir = scratch("style");
    let out = |k: usize| dir.join(format!("out{k}.bvh"));
    let run = |k: usize| {
        let out = out(k);
        let args = [
            "style",
            "--content",
            s(&content),
            "--style",
            s(&style),
            "--model",
            s(model),
            "--out",
            s(&out),
            "--iterations",
            "40",
            "--constraint-iterations",
            "30",
            "--json",
        ];
        let run = manifold(&args);
        assert!(run.status.success(), "style: {}", text(&run.stderr));
        json(&run.stdout)
    };
    let j = run(0);
    eprintln!("style: {j}");
    let n = |key: &str| j[key].as_f64().unwrap_or_else(|| panic!("{key}: {j}"));
    assert!(n("gram_distance_to_style") < 0.8 * n("content_gram_distance_to_style"), "{j}");
    assert!(n("content_distance") < n("style_clip_content_distance"), "{j}");
    assert!(n("foot_skate_cm") < 0.3, "{j}");
    manifold_motion::bvh::read(&out(0)).expect("our reader reads what style wrote");
    run(1);
    assert_eq!(std::fs::read(out(0)).unwrap(), std::fs::read(out(1)).unwrap(), "the same command, other bytes");

    // Errors name what is wrong.
    let bad = manifold(&[
        "style",
        "--content",
        s(&content),
        "--style",
        "nowhere.bvh",
        "--model",
        s(model),
        "--out",
        s(&out(2)),
    ]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("nowhere.bvh"), "{}", text(&bad.stderr));
    let bad = manifold(&[
        "style",
        "--content",
        s(&content),
        "--style",
        s(&style),
        "--model",
        s(model),
        "--out",
        s(&out(2)),
        "--style-weight",
        "-1",
    ]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("--style-weight"), "{}", text(&bad.stderr));
}

/// `manifold style-eval` on six captures, two motions in two styles, with the `_002` takes held out:
/// the classifier is scored on the two held-out captures, and each motion's normal capture is
/// carried into the other style, from the held-out takes where they have both and from training
/// captures where they have none. The totals are the sums of the styles' rows and of the pairs'
/// own results, and the text says what the JSON says. Without held-out captures the dataset is
/// refused, naming it, before the model is read.
#[test]
fn style_eval_scores_held_out_captures_and_transfers_and_reports_them_consistently() {
    let test = "fixing::style_eval_scores_held_out_captures_and_transfers_and_reports_them_consistently";
    let Some(model) = released(test) else { return };
    let folder = shared::shared_dir(test, "data/bandai-namco-2").unwrap();
    let dir = scratch("style-eval");
    let clips = dir.join("clips");
    std::fs::create_dir_all(&clips).unwrap();
    let names = ["run_normal_001", "run_normal_002", "run_elderly_001", "run_elderly_002"];
    for name in names.iter().chain(&["walk-turn-left_normal_001", "walk-turn-left_elderly_001"]) {
        let file = format!("dataset-2_{name}.bvh");
        std::os::unix::fs::symlink(folder.join(&file), clips.join(&file)).unwrap();
    }
    let data = dir.join("data.safetensors");
    let prepare = |extra: &[&str]| {
        let mut args = vec!["prepare", s(&clips), "--out", s(&data), "--quirks", "original", "--proportions", "source"];
        args.extend(["--validation", "0"].iter().chain(extra));
        let run = manifold(&args);
        assert!(run.status.success(), "prepare: {}", text(&run.stderr));
    };
    prepare(&[]);
    let run = manifold(&["style-eval", "--data", s(&data), "--model", "nowhere.safetensors"]);
    let said = text(&run.stderr);
    assert!(!run.status.success() && said.contains("no validation captures") && said.contains(s(&data)), "{said}");
    assert!(!said.contains("nowhere"), "refused before the model is read: {said}");

    prepare(&["--hold-out", "_002"]);
    let eval = |extra: &[&str]| {
        let mut args = vec!["style-eval", "--data", s(&data), "--model", s(model), "--frames", "120"];
        args.extend(["--iterations", "20", "--constraint-iterations", "10"].iter().chain(extra));
        let run = manifold(&args);
        assert!(run.status.success(), "style-eval: {}", text(&run.stderr));
        text(&run.stdout).to_string()
    };
    let j = json(eval(&["--json"]).as_bytes());
    eprintln!("style-eval: {j}");
    let windows = manifold_motion::dataset::read(&data).unwrap();
    let training = (0..windows.len()).filter(|&n| !windows.files[windows.window_file[n] as usize].validation).count();
    assert_eq!(j["training_windows"], training, "{j}");
    assert_eq!((j["validation_captures"].as_u64(), j["transfers"].as_u64()), (Some(2), Some(2)), "{j}");

    let pairs = j["pairs"].as_array().unwrap();
    let ends = |pair: &serde_json::Value, key: &str, name: &str| pair[key].as_str().unwrap().ends_with(name);
    let (run, walk) = (&pairs[0], &pairs[1]);
    assert!(ends(run, "content", "run_normal_002.bvh") && ends(run, "style", "run_elderly_002.bvh"), "{run}");
    assert!(run["content_validation"] == true && run["style_validation"] == true, "{run}");
    assert!(ends(walk, "content", "left_normal_001.bvh") && ends(walk, "style", "left_elderly_001.bvh"), "{walk}");
    assert!(walk["content_validation"] == false && walk["style_validation"] == false, "{walk}");
    assert!(pairs.iter().all(|p| p["target"] == "elderly"), "{j}");

    let styles = j["per_style"].as_array().unwrap();
    let mut labels: Vec<&str> = styles.iter().map(|r| r["style"].as_str().unwrap()).collect();
    labels.sort();
    assert_eq!(labels, ["elderly", "normal"], "{j}");
    let sum = |key: &str| styles.iter().map(|r| r[key].as_u64().unwrap()).sum::<u64>();
    assert_eq!((sum("validation_captures"), sum("transfers")), (2, 2), "{j}");
    assert_eq!(sum("validation_correct"), j["validation_correct"].as_u64().unwrap(), "{j}");
    let landed = pairs.iter().filter(|p| p["classified"] == p["target"]).count() as u64;
    assert_eq!((sum("transfers_landed"), j["transfers_landed"].as_u64()), (landed, Some(landed)), "{j}");
    assert_eq!(j["transfer_share_on_target"].as_f64(), Some(landed as f64 / 2.0), "{j}");
    let skate: Vec<f64> = pairs.iter().map(|p| p["foot_skate_cm"].as_f64().unwrap()).collect();
    assert!((j["foot_skate_cm_mean"].as_f64().unwrap() - (skate[0] + skate[1]) / 2.0).abs() < 1e-12, "{j}");

    let said = eval(&[]);
    let right = j["validation_correct"].as_u64().unwrap();
    let first =
        format!("over {training} training windows: {right}/2 validation captures ({:.0} %)", 50.0 * right as f64);
    assert!(said.contains(&first), "{first:?} in\n{said}");
    assert!(said.contains(&format!("transfers on their target style: {landed}/2")), "{said}");
    for row in styles {
        let cells = format!("{}/{}", row["validation_correct"], row["validation_captures"]);
        let line = said.lines().find(|l| l.starts_with(row["style"].as_str().unwrap())).unwrap_or("");
        assert!(
            line.contains(&cells) && line.contains(&format!("{}/{}", row["transfers_landed"], row["transfers"])),
            "{said}"
        );
    }
}

/// `manifold fix --missing-joint` writes a clip whose other joints are the input's and repeats.
#[test]
fn fix_fills_a_missing_joint_and_repeats_bit_for_bit() {
    let test = "fixing::fix_fills_a_missing_joint_and_repeats_bit_for_bit";
    let Some(model) = released(test) else { return };
    let input = shared::shared_file(test, "data/bandai-namco-2/dataset-2_run_normal_002.bvh").unwrap();
    let dir = scratch("fix");
    let out = |k: usize| dir.join(format!("fixed{k}.bvh"));
    for k in 0..2 {
        let out = out(k);
        let args = ["fix", s(&input), "--model", s(model), "--out", s(&out), "--missing-joint", "LeftHand", "--json"];
        let run = manifold(&args);
        assert!(run.status.success(), "fix: {}", text(&run.stderr));
        let j = json(&run.stdout);
        assert!(j["fixed"]["foot_skate_cm"].as_f64().unwrap() < 0.5, "{j}");
    }
    assert_eq!(std::fs::read(out(0)).unwrap(), std::fs::read(out(1)).unwrap());
    manifold_motion::bvh::read(&out(0)).expect("our reader reads what fix wrote");
    let bad = manifold(&["fix", s(&input), "--model", s(model), "--out", s(&out(2)), "--missing-joint", "Tail"]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("Tail"), "{}", text(&bad.stderr));
}

#[test]
fn blend_plans_weigh_b_as_asked() {
    use manifold_editor::blend::Plan;
    let mix = Plan::mix(100, 80, 0.25).unwrap();
    assert_eq!((mix.frames(), mix.offset, mix.mixed()), (80, 0, 0..80));
    assert!(mix.weights.iter().all(|&w| w == 0.25));
    let t = Plan::transition(100, 50, 41, 20).unwrap();
    assert_eq!((t.offset, t.frames(), t.mixed()), (40, 90, 41..60), "B starts on an even frame");
    assert!(t.weights[..41].iter().all(|&w| w == 0.0) && t.weights[60..].iter().all(|&w| w == 1.0));
    assert!(t.weights.windows(2).all(|w| w[0] <= w[1]), "the weight only rises");
    for bad in [Plan::transition(100, 50, 90, 20), Plan::transition(100, 10, 40, 20), Plan::mix(10, 10, 1.5)] {
        assert!(bad.is_err());
    }
}

/// `manifold blend` on real captures, a walk into a run: the hidden-space transition skates less
/// than the naive one and stays nearer the manifold, and the same command writes the same bytes.
#[test]
fn a_hidden_space_transition_skates_less_than_the_naive_one_and_repeats() {
    let test = "fixing::a_hidden_space_transition_skates_less_than_the_naive_one_and_repeats";
    let Some(model) = released(test) else { return };
    let folder = shared::shared_dir(test, "data/bandai-namco-2").unwrap();
    let (a, b) = (folder.join("dataset-2_walk_normal_001.bvh"), folder.join("dataset-2_run_normal_002.bvh"));
    let dir = scratch("blend");
    let run_with = |b: &Path, k: usize| {
        let out = dir.join(format!("blend{k}.bvh"));
        let args = [
            "blend",
            s(&a),
            s(b),
            "--model",
            s(model),
            "--transition-at",
            "200",
            "--over",
            "30",
            "--out",
            s(&out),
            "--json",
        ];
        let run = manifold(&args);
        assert!(run.status.success(), "blend: {}", text(&run.stderr));
        (json(&run.stdout), std::fs::read(&out).unwrap())
    };
    let run = |k: usize| run_with(&b, k);
    let (j, bytes) = run(0);
    eprintln!("blend: {j}");
    let v = |method: &str, key: &str| j[method][key].as_f64().unwrap_or_else(|| panic!("{method}.{key}: {j}"));
    assert!(v("hidden", "foot_skate_cm") < v("naive", "foot_skate_cm"), "{j}");
    assert!(v("hidden", "distance_from_manifold_cm") < v("naive", "distance_from_manifold_cm"), "{j}");
    assert_eq!(run(1).1, bytes, "the same command, other bytes");
    // Nothing the features place hangs from the head. A walk and a run are one rig, so IK starts
    // from A's frames and B's mixed by B's weight: the head is A's up to where B comes in, and
    // once B is all in, B's own. (Held from A's last frame followed, it was off B's by up to 11.1°;
    // carried from there by B's turn since B came in, it kept A's last turn beneath that.)
    let result = manifold_motion::bvh::read(&dir.join("blend0.bvh")).unwrap();
    let [from_a, from_b] =
        [&a, &b].map(|p| manifold_motion::resample::resample(&manifold_motion::bvh::read(p).unwrap(), 60.0));
    // The result's last frame is extrapolated (the features look one frame ahead).
    let end = (result.frames() - 1).min(200 + from_b.frames());
    let head = result.skeleton.find("Head").unwrap();
    let apart = |m: &manifold_motion::Motion, f: usize, n: &manifold_motion::Motion, g: usize| {
        m.local_rotations(f)[head].angle_between(n.local_rotations(g)[head]).to_degrees()
    };
    let (early, late, held) = (
        (0..200).map(|f| apart(&result, f, &from_a, f)).fold(0.0, f32::max),
        (230..end).map(|f| apart(&result, f, &from_b, f - 200)).fold(0.0, f32::max),
        (230..end).map(|f| apart(&from_a, 199, &from_b, f - 200)).fold(0.0, f32::max),
    );
    eprintln!("the head {early:.3}° off A's before B, {late:.3}° off B's after; A's last {held:.1}° off B's");
    assert!(held > 3.0, "A's last head turn is at most {held}° off B's: the test holds nothing");
    assert!(early < 0.1 && late < 0.5, "the head turns {early}° otherwise than A's before B, {late}° than B's after");
    // B under an exporter's prefix is another rig by name, whose rest stands as A's: B's turns
    // from its rest are carried onto A's, and the head is B's own once B is all in, as before.
    let mut renamed = manifold_motion::bvh::read(&b).unwrap();
    renamed.skeleton.joints.iter_mut().for_each(|j| j.name = format!("Character1_{}", j.name));
    let other_rig = dir.join("b-renamed.bvh");
    manifold_motion::bvh::write(&renamed, &other_rig).unwrap();
    run_with(&other_rig, 2);
    let result = manifold_motion::bvh::read(&dir.join("blend2.bvh")).unwrap();
    let late = (230..end).map(|f| apart(&result, f, &from_b, f - 200)).fold(0.0, f32::max);
    eprintln!("from B on another rig of the same rest, the head {late:.3}° off B's after");
    assert!(late < 0.5, "from B on another rig, the head turns {late}° otherwise than B's after");
    let bad = manifold(&["blend", s(&a), s(&b), "--model", s(model), "--out", s(&dir.join("x.bvh"))]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("--transition-at"), "{}", text(&bad.stderr));
}

/// `manifold index` then `manifold search` on real captures: a query that is in the index finds
/// its own windows first at distance 0; with `--others` it does not; labels give a precision; and
/// a damaged or foreign index file is an error that names it.
#[test]
fn search_finds_a_clip_s_own_windows_first_and_refuses_damaged_indexes() {
    let test = "fixing::search_finds_a_clip_s_own_windows_first_and_refuses_damaged_indexes";
    let Some(model) = released(test) else { return };
    let folder = shared::shared_dir(test, "data/bandai-namco-2").unwrap();
    let dir = scratch("search");
    let clips = dir.join("clips");
    std::fs::create_dir_all(&clips).unwrap();
    for name in ["walk_normal_001", "walk_elderly_002", "run_normal_002", "run_active_001", "walk_active_003"] {
        let file = format!("dataset-2_{name}.bvh");
        std::os::unix::fs::symlink(folder.join(&file), clips.join(&file)).unwrap();
    }
    let (data, index) = (dir.join("data.safetensors"), dir.join("index.safetensors"));
    // The released model reads the original's features; a dataset of the corrected ones is refused.
    let run = manifold(&["prepare", s(&clips), "--out", s(&data)]);
    assert!(run.status.success(), "prepare: {}", text(&run.stderr));
    let run = manifold(&["index", s(&data), "--model", s(model), "--out", s(&index)]);
    assert!(!run.status.success() && text(&run.stderr).contains("--quirks original"), "{}", text(&run.stderr));
    let run = manifold(&["prepare", s(&clips), "--out", s(&data), "--quirks", "original"]);
    assert!(run.status.success(), "prepare: {}", text(&run.stderr));
    // … and it reads each clip in its own proportions: a dataset in the canonical body is refused.
    let run = manifold(&["index", s(&data), "--model", s(model), "--out", s(&index)]);
    assert!(!run.status.success() && text(&run.stderr).contains("--proportions source"), "{}", text(&run.stderr));
    let run = manifold(&["prepare", s(&clips), "--out", s(&data), "--quirks", "original", "--proportions", "source"]);
    assert!(run.status.success(), "prepare: {}", text(&run.stderr));
    let run = manifold(&["index", s(&data), "--model", s(model), "--out", s(&index)]);
    assert!(run.status.success(), "index: {}", text(&run.stderr));
    let query = clips.join("dataset-2_walk_elderly_002.bvh");
    let search = |extra: &[&str]| {
        let mut args = vec!["search", "--index", s(&index), "--query", s(&query), "--k", "3", "--json"];
        args.extend(extra);
        let run = manifold(&args);
        assert!(run.status.success(), "search: {}", text(&run.stderr));
        json(&run.stdout)
    };
    let j = search(&[]);
    let top = &j["results"][0]["matches"][0];
    assert!(top["file"].as_str().unwrap().ends_with("walk_elderly_002.bvh") && top["start"] == 0, "{j}");
    assert!(top["distance"].as_f64().unwrap() < 1e-3, "{j}");
    // The nearest three are the query's own windows, so both labels match on all of them.
    assert!(j["precision_content"] == 1.0 && j["precision_style"] == 1.0, "{j}");
    let j = search(&["--others"]);
    let matches = j["results"][0]["matches"].as_array().unwrap();
    assert_eq!(matches.len(), 3);
    assert!(matches.iter().all(|m| !m["file"].as_str().unwrap().ends_with("walk_elderly_002.bvh")), "{j}");

    let bytes = std::fs::read(&index).unwrap();
    let broken = dir.join("broken.safetensors");
    for damaged in [bytes[..bytes.len() / 2].to_vec(), std::fs::read(&data).unwrap()] {
        std::fs::write(&broken, damaged).unwrap();
        let run = manifold(&["search", "--index", s(&broken), "--query", s(&query)]);
        assert!(!run.status.success() && text(&run.stderr).contains("broken.safetensors"), "{}", text(&run.stderr));
    }
}
