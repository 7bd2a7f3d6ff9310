//! `manifold synth` and `manifold edit` as a user runs them, on networks trained here from the
//! embedded synthetic walks (one epoch each: the mechanics, not the quality, are under test), with our
//! reader and Blender (opt-in) reading what they write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use manifold_motion::clip::{self, Target};
use manifold_motion::features::Quirks;
use manifold_motion::{bvh, synth};

#[path = "support/shared.rs"]
mod shared;

#[path = "support/blender.rs"]
mod blender;

#[path = "support/cli.rs"]
mod cli;
use cli::{manifold, scratch, text};

struct Models {
    cae: PathBuf,
    regressor: PathBuf,
    footstepper: PathBuf,
    /// A synthetic walk written on the canonical skeleton.
    walk: PathBuf,
}

/// The three networks, one epoch each on the embedded synthetic walks, trained once per run.
fn models() -> &'static Models {
    static MODELS: OnceLock<Models> = OnceLock::new();
    MODELS.get_or_init(|| {
        let dir = scratch("models");
        let path = |name: &str| dir.join(format!("{name}.safetensors"));
        let train = |args: &[&str]| {
            let run = Command::new(env!("CARGO_BIN_EXE_train")).args(args).output().unwrap();
            assert!(run.status.success(), "train {args:?}: {}", text(&run.stderr));
        };
        let (cae, regressor, footstepper) = (path("cae"), path("regressor"), path("footstepper"));
        let s = |p: &Path| p.to_str().unwrap().to_string();
        train(&["cae", "--epochs", "1", "--batch", "8", "--out", &s(&cae)]);
        train(&["regressor", "--epochs", "1", "--batch", "8", "--cae", &s(&cae), "--out", &s(&regressor)]);
        train(&["footstepper", "--epochs", "1", "--batch", "8", "--out", &s(&footstepper)]);
        let walk = dir.join("walk.bvh");
        let w = synth::walk(synth::Gait { seconds: 3.0, ..synth::Gait::walk(15.0, 0.3) });
        let f = manifold_motion::features::extract(&w.motion, Quirks::Corrected);
        let motion = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::canonical()).unwrap();
        bvh::write(&motion, &walk).unwrap();
        Models { cae, regressor, footstepper, walk }
    })
}

fn synth_run(extra: &[&str], out: &Path) -> Output {
    let m = models();
    let mut args = vec![
        "synth",
        "--regressor",
        m.regressor.to_str().unwrap(),
        "--footstepper",
        m.footstepper.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    manifold(&args)
}

fn json(run: &Output) -> serde_json::Value {
    assert!(run.status.success(), "{}", text(&run.stderr));
    serde_json::from_str(text(&run.stdout).trim()).unwrap_or_else(|e| panic!("{e}: {}", text(&run.stdout)))
}

#[test]
fn synth_of_every_preset_writes_bvh_our_reader_and_blender_read_and_repeats_bit_for_bit() {
    let dir = scratch("presets");
    for preset in ["straight", "circle", "figure8", "zigzag", "stop-go"] {
        let out = dir.join(format!("{preset}.bvh"));
        let r = json(&synth_run(&["--preset", preset, "--seconds", "2.5", "--iterations", "10", "--json"], &out));
        let frames = r["frames"].as_u64().unwrap() as usize;
        assert!(frames > 140, "{preset}: {frames} frames for 2.5 s");
        let motion = bvh::read(&out).unwrap();
        assert_eq!(motion.frames(), frames + 1, "{preset}: the BVH keeps the features' frames and the one they drop");
        for key in [
            "foot_skate_cm",
            "foot_skate_before_cm",
            "skating_ratio",
            "bone_length_error_percent",
            "path_error_mean_cm",
            "speed_achieved_m_s",
        ] {
            assert!(r[key].as_f64().is_some_and(f64::is_finite), "{preset}: {key} is {}", r[key]);
        }
        for stage in ["footsteps", "synthesis", "constraints", "output"] {
            assert!(r["stage_seconds"][stage].as_f64().is_some(), "{preset}: no {stage} time");
        }
        // The root follows the path: the trajectory channels are the path's own.
        assert!(r["path_error_mean_cm"].as_f64().unwrap() < 5.0, "{preset}: {}", r["path_error_mean_cm"]);
        let requested = r["speed_requested_m_s"].as_f64().unwrap();
        assert!((r["speed_achieved_m_s"].as_f64().unwrap() - requested).abs() < 0.1 * requested, "{preset}: {r}");
    }
    // The same command writes the same bytes.
    let again = dir.join("circle-again.bvh");
    json(&synth_run(&["--preset", "circle", "--seconds", "2.5", "--iterations", "10", "--json"], &again));
    assert_eq!(
        std::fs::read(dir.join("circle.bvh")).unwrap(),
        std::fs::read(&again).unwrap(),
        "synth is deterministic"
    );
    // Onto another file's skeleton.
    let onto = dir.join("onto.bvh");
    json(&synth_run(
        &[
            "--preset",
            "straight",
            "--seconds",
            "2",
            "--iterations",
            "5",
            "--json",
            "--onto",
            models().walk.to_str().unwrap(),
        ],
        &onto,
    ));
    assert_eq!(bvh::read(&onto).unwrap().skeleton.len(), bvh::read(&models().walk).unwrap().skeleton.len());
    match std::env::var("MANIFOLD_BLENDER") {
        Ok(blender) => eprintln!("synth: {}", blender::check(&blender, "synth", &dir.join("figure8.bvh"))),
        Err(_) => shared::not_run(
            "synthesis::synth_of_every_preset…: Blender",
            "MANIFOLD_BLENDER is unset (apt-get install blender)",
        ),
    }
}

#[test]
fn synth_names_what_is_wrong() {
    let dir = scratch("errors");
    let out = dir.join("out.bvh");
    let bad = [
        ("one", r#"{"points": [{"x": 0, "z": 0}]}"#, "at least 2"),
        ("repeated", r#"{"points": [{"x": 0, "z": 0}, {"x": 0, "z": 0}]}"#, "repeats point 0"),
        ("infinite", r#"{"points": [{"x": 0, "z": 0}, {"x": 1e999, "z": 0}]}"#, "infinite.json"),
        ("speed", r#"{"points": [{"x": 0, "z": 0}, {"x": 0, "z": 100, "speed": -1}]}"#, "speed -1"),
        ("unknown", r#"{"points": [{"x": 0, "z": 0}, {"x": 0, "z": 100}], "colour": 3}"#, "unknown field"),
        ("far", r#"{"points": [{"x": 0, "z": 0}, {"x": 0, "z": 1e8}]}"#, "walking it takes up to"),
    ];
    for (name, body, says) in bad {
        let path = dir.join(format!("{name}.json"));
        std::fs::write(&path, body).unwrap();
        let run = synth_run(&["--path", path.to_str().unwrap()], &out);
        let err = text(&run.stderr);
        assert!(!run.status.success() && err.contains(says) && err.contains(&format!("{name}.json")), "{name}: {err}");
    }
    assert!(!out.exists(), "a refused path writes nothing");
    let m = models();
    let run = manifold(&[
        "synth",
        "--regressor",
        m.footstepper.to_str().unwrap(),
        "--footstepper",
        m.footstepper.to_str().unwrap(),
        "--preset",
        "straight",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = text(&run.stderr);
    assert!(!run.status.success() && err.contains("--regressor") && err.contains("not a trajectory network"), "{err}");
    let run = synth_run(&["--preset", "nowhere"], &out);
    assert!(!run.status.success() && text(&run.stderr).contains("stop-go"), "{}", text(&run.stderr));
    // A speed the training data never reached: it runs, with a warning that gives the range.
    let run = synth_run(&["--preset", "straight", "--seconds", "1", "--iterations", "2", "--speed", "9"], &out);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(text(&run.stderr).contains("the training data covered"), "{}", text(&run.stderr));
}

/// The canonical walk's right hand at one frame, in the file's world.
fn hand_at(walk: &Path, frame: usize) -> [f32; 3] {
    let motion = bvh::read(walk).unwrap();
    let j = motion.skeleton.joints.iter().position(|j| j.name == "RightHand").unwrap();
    motion.global_positions()[frame * motion.skeleton.len() + j].to_array()
}

#[test]
fn edit_pins_a_joint_lowers_skating_and_repeats_bit_for_bit() {
    let dir = scratch("edit");
    let m = models();
    let hand = hand_at(&m.walk, 60);
    let pins = dir.join("pins.toml");
    std::fs::write(
        &pins,
        format!(
            "[[pin]]\njoint = \"RightHand\"\nframes = [55, 65]\nposition = [{}, {}, {}]\nspace = \"world\"\nweight = 1\n",
            hand[0] + 1.0,
            hand[1] + 2.0,
            hand[2]
        ),
    )
    .unwrap();
    let edit = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "edit",
            m.walk.to_str().unwrap(),
            "--model",
            m.cae.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
        ];
        args.extend(extra);
        manifold(&args)
    };
    let (a, b) = (dir.join("a.bvh"), dir.join("b.bvh"));
    let r = json(&edit(&a, &["--constraints", pins.to_str().unwrap()]));
    let pin = &r["pins"][0];
    // Within 1 cm: the canonical unit is 5.644 cm.
    let cm = pin["distance_mean"].as_f64().unwrap() * pin["unit_cm"].as_f64().unwrap();
    assert!(cm < 1.0, "the pinned hand ends {cm} cm from its target: {r}");
    assert!(pin["distance_before"].as_f64().unwrap() > 1.5, "the pin asked for a move: {r}");
    let (projected, edited) = (r["foot_skate_projected_cm"].as_f64().unwrap(), r["foot_skate_cm"].as_f64().unwrap());
    assert!(edited < projected, "skating {projected} projected, {edited} edited");
    assert!(r["mpjpe_from_projection_cm"].as_f64().is_some());
    assert_eq!(
        bvh::read(&a).unwrap().skeleton.len(),
        bvh::read(&m.walk).unwrap().skeleton.len(),
        "on the clip's own skeleton"
    );
    json(&edit(&b, &["--constraints", pins.to_str().unwrap()]));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "edit is deterministic");

    for (name, body, says) in [
        (
            "joint",
            "[[pin]]\njoint = \"Tail\"\nframes = [1, 2]\nposition = [0, 0, 0]\n",
            "the joints that can be pinned are",
        ),
        (
            "frames",
            "[[pin]]\njoint = \"RightHand\"\nframes = [10, 100000]\nposition = [0, 0, 0]\n",
            "outside the input's",
        ),
        (
            "space",
            "[[pin]]\njoint = \"RightHand\"\nframes = [1, 2]\nposition = [0, 0, 0]\nspace = \"moon\"\n",
            "space `moon`",
        ),
    ] {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, body).unwrap();
        let run = edit(&dir.join("never.bvh"), &["--constraints", file.to_str().unwrap()]);
        let err = text(&run.stderr);
        assert!(!run.status.success() && err.contains(says) && err.contains(&format!("{name}.toml")), "{name}: {err}");
    }
    assert!(!dir.join("never.bvh").exists());
}

/// Mean root-local joint distance per frame between two clips' features.
fn per_frame_error(a: &Path, b: &Path) -> Vec<f32> {
    use manifold_motion::layout::{self, CHANNELS};
    let load = |p: &Path| {
        let auto = manifold_motion::retarget::SkeletonChoice::Auto;
        clip::Clip::load(p, &auto, 60.0).unwrap().features(Quirks::Corrected).data
    };
    let (fa, fb) = (load(a), load(b));
    fa.chunks(CHANNELS)
        .zip(fb.chunks(CHANNELS))
        .map(|(x, y)| {
            let joints = 1..manifold_motion::canonical::JOINTS;
            let d = |j: usize| {
                let r = layout::joint(j);
                ((x[r.start] - y[r.start]).powi(2)
                    + (x[r.start + 1] - y[r.start + 1]).powi(2)
                    + (x[r.start + 2] - y[r.start + 2]).powi(2))
                .sqrt()
            };
            joints.clone().map(d).sum::<f32>() / joints.len() as f32
        })
        .collect()
}

#[test]
fn a_long_clip_is_edited_in_chunks_whose_seams_are_no_worse() {
    let dir = scratch("chunks");
    let m = models();
    let long = dir.join("long.bvh");
    let w = synth::walk(synth::Gait { seconds: 12.0, ..synth::Gait::walk(15.0, 0.2) });
    let f = manifold_motion::features::extract(&w.motion, Quirks::Corrected);
    bvh::write(&clip::to_motion(&f.data, f.frame_time, f.placement, &Target::canonical()).unwrap(), &long).unwrap();
    let edit = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "edit",
            long.to_str().unwrap(),
            "--model",
            m.cae.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
            "--iterations",
            "40",
        ];
        args.extend(extra);
        json(&manifold(&args))
    };
    let (whole, chunked) = (dir.join("whole.bvh"), dir.join("chunked.bvh"));
    assert_eq!(edit(&whole, &[])["chunks"], 1);
    let r = edit(&chunked, &["--chunk-frames", "240"]);
    let chunks = r["chunks"].as_u64().unwrap() as usize;
    assert!(chunks >= 4, "{r}");
    let error = per_frame_error(&long, &chunked);
    let plan = manifold_editor::chunks::plan(error.len(), 240, 60).unwrap();
    assert_eq!(plan.len(), chunks);
    let seam = |t: usize| plan.windows(2).any(|w| (w[1].start..w[0].end).contains(&t));
    let mean = |pick: &dyn Fn(usize) -> bool| {
        let v: Vec<f32> = (0..error.len()).filter(|&t| pick(t)).map(|t| error[t]).collect();
        v.iter().sum::<f32>() / v.len() as f32
    };
    let (at_seams, elsewhere) = (mean(&seam), mean(&|t| !seam(t)));
    assert!(at_seams <= 1.1 * elsewhere, "error {at_seams} at the seams, {elsewhere} elsewhere");
    let apart = per_frame_error(&whole, &chunked);
    let whole_error = per_frame_error(&long, &whole);
    let (apart, whole_error) =
        (apart.iter().sum::<f32>() / apart.len() as f32, whole_error.iter().sum::<f32>() / whole_error.len() as f32);
    eprintln!(
        "chunks: error {at_seams:.3} at seams, {elsewhere:.3} elsewhere, {whole_error:.3} unchunked; chunked-to-whole {apart:.3}"
    );
}

/// The released Γ (`import-holden`) drives a Υ of ours: it reads root motion normalised with its own
/// statistics, not Υ's.
#[test]
fn synth_takes_the_released_footstepper() {
    let test = "synthesis::synth_takes_the_released_footstepper";
    let Some(network) = shared::shared_file(test, "data/holden-release/network_footstepper.npz") else { return };
    let own = shared::shared_file(test, "data/holden-release/preprocess_footstepper.npz").unwrap();
    let core = shared::shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let dir = scratch("released");
    let released = dir.join("released-footstepper.safetensors");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let run = manifold(&["import-holden", &s(&network), &s(&own), &s(&core), "--out", &s(&released)]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let out = dir.join("walk.bvh");
    let run = manifold(&[
        "synth",
        "--regressor",
        &s(&models().regressor),
        "--footstepper",
        &s(&released),
        "--preset",
        "circle",
        "--seconds",
        "2",
        "--iterations",
        "10",
        "--json",
        "--out",
        &s(&out),
    ]);
    let r = json(&run);
    assert!(r["foot_skate_cm"].as_f64().is_some_and(f64::is_finite), "{r}");
    assert_eq!(bvh::read(&out).unwrap().frames(), r["frames"].as_u64().unwrap() as usize + 1);
}
