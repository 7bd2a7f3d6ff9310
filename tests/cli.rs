//! `manifold prepare` and `manifold retarget` run as a user runs them: the built binary on real files,
//! and Blender (opt-in) as the real client of what they write.

use std::path::{Path, PathBuf};
use std::process::Command;

use manifold_motion::{bvh, dataset};

#[path = "support/shared.rs"]
mod shared;

#[path = "support/blender.rs"]
mod blender;

#[path = "support/cli.rs"]
mod cli;
use cli::{manifold, manifold_in, scratch, text};

const BANDAI: &str = "data/bandai-namco-2";

#[test]
fn prepare_writes_windows_splits_and_metadata_and_lists_skipped_files() {
    let test = "cli::prepare_writes_windows_splits_and_metadata_and_lists_skipped_files";
    let Some(data) = shared::shared_dir(test, BANDAI) else { return };
    let dir = scratch("prepare");
    let input = dir.join("clips");
    std::fs::create_dir_all(input.join("nested")).unwrap();
    let names =
        ["walk_normal_001", "walk_normal_002", "run_active_001", "walk-turn-left_youthful_003", "walk_elderly_004"];
    for (i, name) in names.iter().enumerate() {
        let to = if i % 2 == 0 {
            input.join(format!("{name}.bvh"))
        } else {
            input.join("nested").join(format!("{name}.bvh"))
        };
        std::fs::copy(data.join(format!("dataset-2_{name}.bvh")), to).unwrap();
    }
    // One capture cut short in the middle of a row, as a recording that stopped leaves it: read, with
    // a warning that names it.
    let cut = input.join("nested").join("walk_normal_002.bvh");
    let whole = std::fs::read_to_string(&cut).unwrap();
    std::fs::write(&cut, &whole[..whole.len() * 7 / 10]).unwrap();
    std::fs::write(input.join("broken.bvh"), "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0\n").unwrap();
    std::fs::write(input.join("notes.txt"), "not motion").unwrap();
    let out = dir.join("data.safetensors");

    let run = manifold(&[
        "prepare",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--mirror",
        "--validation",
        "0.3",
    ]);
    let (stdout, stderr) = (text(&run.stdout), text(&run.stderr));
    assert!(run.status.success(), "prepare failed:\n{stdout}\n{stderr}");
    assert!(
        stderr.contains("broken.bvh") && stderr.contains(":4:"),
        "the broken file and its line are reported:\n{stderr}"
    );
    assert!(
        stderr.lines().any(|l| l.starts_with("warning:")
            && l.contains("walk_normal_002.bvh:")
            && l.contains("the header says")
            && l.contains("are read")),
        "the cut file's row count is warned of:\n{stderr}"
    );
    assert!(stderr.contains("so the file was cut short"), "the cut row is warned of:\n{stderr}");
    assert!(
        stdout.contains("5 used, 1 skipped") && stdout.contains("windows") && stdout.contains("minutes"),
        "{stdout}"
    );

    let data = dataset::read(&out).unwrap();
    assert_eq!(data.files.len(), 5);
    assert_eq!(data.windows.len(), data.len() * 73 * 240);
    assert_eq!(data.window_mirrored.iter().filter(|&&m| m == 1).count() * 2, data.len());
    // Splits by source file: every window of a file is on its file's side.
    for n in 0..data.len() {
        let file = &data.files[data.window_file[n] as usize];
        assert_eq!(data.window_split[n] == 1, file.validation, "window {n} of {}", file.path);
    }
    let held = data.files.iter().filter(|f| f.validation).count();
    assert!((1..5).contains(&held), "{held} of 5 files held out");
    assert_eq!(data.mean.len(), 73);
    assert!(data.std.iter().all(|s| s.is_finite() && *s > 0.0));
    assert!(data.files.iter().all(|f| f.joint_map == "bandai" && (f.scale - 0.1848).abs() < 0.002));
    assert!(stdout.contains("peak memory") && stdout.contains(" MB"), "prepare says its time and memory:\n{stdout}");

    // A style left out whole, and the training clips in jittered bodies; jitter needs the one body.
    let held_out = dir.join("held.safetensors");
    let (i, o) = (input.to_str().unwrap(), held_out.to_str().unwrap());
    let run = manifold(&[
        "prepare",
        i,
        "--out",
        o,
        "--validation",
        "0.3",
        "--hold-out",
        "_elderly_",
        "--bone-jitter",
        "0.1",
        "--turning",
        "90",
        "--arm-mix",
        "0.5",
        "--reverse",
        "0.25",
    ]);
    let said = text(&run.stdout);
    assert!(run.status.success(), "{said}\n{}", text(&run.stderr));
    assert!(said.contains("held out  1 files by name (_elderly_)") && said.contains("jittered ±10 %"), "{said}");
    assert!(
        said.contains("turned by up to 90 °/s")
            && said.contains("50 % of the training clips take another")
            && said.contains("25 % of the training clips play backwards"),
        "{said}"
    );
    let held = dataset::read(&held_out).unwrap();
    assert_eq!((held.bone_jitter, held.turning, held.arm_mix, held.reverse), (0.1, 90.0, 0.5, 0.25));
    for f in &held.files {
        assert_eq!(
            f.validation,
            f.path.contains("_elderly_") || data.files.iter().any(|d| d.validation && d.path == f.path)
        );
    }
    for (args, complaint) in [
        (["--bone-jitter", "0.1", "--proportions", "source"], "--proportions canonical"),
        (["--arm-mix", "0.5", "--proportions", "source"], "keeps bone lengths only in one body"),
        (["--root-weight", "0", "", ""], "--root-weight 0 must be above 0"),
        (["--turning", "1000", "", ""], "--turning 1000 must be in [0, 720]"),
        (["--arm-mix", "1.5", "", ""], "--arm-mix 1.5 must be in [0, 1]"),
        (["--reverse", "2", "", ""], "--reverse 2 must be in [0, 1]"),
        (["--tempo", "1.5", "", ""], "--tempo 1.5 must be in [0, 1]"),
        (["--shoulder-jitter", "60", "", ""], "--shoulder-jitter 60 must be in [0, 45]"),
    ] {
        let args: Vec<&str> = ["prepare", i, "--out", o].into_iter().chain(args).filter(|a| !a.is_empty()).collect();
        let run = manifold(&args);
        assert!(!run.status.success() && text(&run.stderr).contains(complaint), "{args:?}: {}", text(&run.stderr));
    }

    // The viewer shows chosen windows of it, one clip each.
    let page = dir.join("windows.html");
    let run = manifold(&["view", out.to_str().unwrap(), "--windows", "1..3", "--out", page.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let listed = text(&run.stdout);
    assert!(listed.contains("data#1 (") && listed.contains("data#2 (") && !listed.contains("data#3"), "{listed}");

    // Python's safetensors reads it too, where the check is switched on (.ci/run installs it).
    match std::env::var("MANIFOLD_PYTHON") {
        Err(_) => shared::not_run(
            &format!("{test} (python part)"),
            "MANIFOLD_PYTHON is unset (a python3 with safetensors and numpy)",
        ),
        Ok(python) => {
            let script = "import sys, json\nfrom safetensors.numpy import load_file\nfrom safetensors import safe_open\n\
                d = load_file(sys.argv[1])\nm = safe_open(sys.argv[1], 'np').metadata()\n\
                print(json.dumps({'windows': list(d['windows'].shape), 'files': len(json.loads(m['files']))}))";
            let run = Command::new(python).args(["-c", script, out.to_str().unwrap()]).output().expect("python runs");
            assert!(run.status.success(), "python could not read the dataset: {}", text(&run.stderr));
            let expect = format!("{{\"windows\": [{}, 73, 240], \"files\": 5}}", data.len());
            assert_eq!(text(&run.stdout).trim(), expect);
        }
    }
}

#[test]
fn prepare_with_nothing_usable_fails_and_writes_nothing() {
    let dir = scratch("prepare-empty");
    std::fs::write(dir.join("broken.bvh"), "HIERARCHY\nROOT Hips\n").unwrap();
    let out = dir.join("data.safetensors");
    let run = manifold(&["prepare", dir.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!run.status.success());
    let stderr = text(&run.stderr);
    assert!(stderr.contains("broken.bvh") && stderr.contains("nothing written"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn retarget_names_a_missing_input() {
    let run = manifold(&["retarget", "/no/such/clip.bvh", "--out", "/tmp/never.bvh"]);
    assert!(!run.status.success());
    assert!(text(&run.stderr).contains("/no/such/clip.bvh"), "{}", text(&run.stderr));
}

/// Exports one clip with `manifold retarget` and returns the written file.
fn retarget(test: &str, source: &Path, onto: &str, fps: &str) -> (PathBuf, String) {
    let dir = scratch(test);
    let out = dir.join("out.bvh");
    let run =
        manifold(&["retarget", source.to_str().unwrap(), "--out", out.to_str().unwrap(), "--onto", onto, "--fps", fps]);
    assert!(run.status.success(), "retarget failed: {}", text(&run.stderr));
    (out, text(&run.stdout))
}

#[test]
fn retarget_onto_the_source_reports_a_small_round_trip_error() {
    let test = "cli::retarget_onto_the_source_reports_a_small_round_trip_error";
    let Some(source) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk-turn-right_normal_002.bvh")) else {
        return;
    };
    let (out, stdout) = retarget("source", &source, "source", "30");
    let mean: f64 = stdout
        .split("mean ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no round-trip error in:\n{stdout}"));
    assert!(mean < 0.5, "{stdout}");
    let (a, b) = (bvh::read(&source).unwrap(), bvh::read(&out).unwrap());
    assert_eq!((a.frames(), a.skeleton.len()), (b.frames(), b.skeleton.len()));
}

#[test]
fn retarget_onto_another_file_uses_that_skeleton() {
    let test = "cli::retarget_onto_another_file_uses_that_skeleton";
    let Some(cmu) = shared::shared_file(test, "data/cmu-xia-sample/old_13_000.bvh") else { return };
    let Some(bandai) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk_normal_003.bvh")) else { return };
    let (out, stdout) = retarget("other", &bandai, cmu.to_str().unwrap(), "60");
    let motion = bvh::read(&out).unwrap();
    assert_eq!(motion.skeleton, bvh::read(&cmu).unwrap().skeleton);
    assert!(stdout.contains("start     the file's first frame"), "another rig starts from its file:\n{stdout}");
    // Nothing the features place hangs from the head, so IK leaves its turn open; the input's own
    // frames give it: the CMU head turns against its neck, from the first frame, by as much as the
    // Bandai-Namco head does against its own, where IK held it still.
    let input = manifold_motion::resample::resample(&bvh::read(&bandai).unwrap(), 60.0);
    let turned = |m: &manifold_motion::Motion, head: usize, f: usize| {
        m.local_rotations(0)[head].angle_between(m.local_rotations(f)[head]).to_degrees()
    };
    let (theirs, ours) = (input.skeleton.find("Head").unwrap(), motion.skeleton.find("Head").unwrap());
    let frames = motion.frames().min(input.frames());
    let most = (0..frames).map(|f| turned(&input, theirs, f)).fold(0.0, f32::max);
    let apart = (0..frames).map(|f| (turned(&input, theirs, f) - turned(&motion, ours, f)).abs()).fold(0.0, f32::max);
    assert!(most > 3.0, "the input's head turns at most {most}°: the test holds nothing");
    assert!(apart < 0.5, "the head turns up to {apart}° otherwise than the input's, which turns up to {most}°");
    // With the feet in the canonical shape, the result stands on the CMU rig's feet, not Bandai-Namco's.
    let feet = scratch("other-feet").join("out.bvh");
    let (input, onto, written) = (bandai.to_str().unwrap(), cmu.to_str().unwrap(), feet.to_str().unwrap());
    let run =
        manifold(&["retarget", input, "--out", written, "--onto", onto, "--proportions", "canonical-pelvis-feet"]);
    assert!(run.status.success(), "retarget failed: {}", text(&run.stderr));
    let pitch = |path: &Path| {
        let clip = manifold_motion::clip::Clip::load(path, &manifold_motion::retarget::SkeletonChoice::Auto, 60.0);
        clip.unwrap().canonical.flat_foot_pitch().expect("a walk stands flat-footed").to_degrees()
    };
    let (result, rig, input) = (pitch(&feet), pitch(&cmu), pitch(&bandai));
    assert!(
        (result - rig).abs() < 3.0,
        "flat feet at {result}° on the CMU rig, its own clip's {rig}°, the input's {input}°"
    );
    // With the shoulders too, the arms hang from the old man's raised shoulders, and the feet still
    // stand as his; with the feet alone they hang from the walker's.
    let shoulders = scratch("other-shoulders").join("out.bvh");
    let written = shoulders.to_str().unwrap();
    let run = manifold(&[
        "retarget",
        bandai.to_str().unwrap(),
        "--out",
        written,
        "--onto",
        onto,
        "--proportions",
        "canonical-pelvis-feet-shoulders",
    ]);
    assert!(run.status.success(), "retarget failed: {}", text(&run.stderr));
    let under = |path: &Path| {
        let clip = manifold_motion::clip::Clip::load(path, &manifold_motion::retarget::SkeletonChoice::Auto, 60.0);
        let d = clip.unwrap().canonical.hanging_shoulders().expect("a walk's arms hang");
        (-d.y).asin().to_degrees()
    };
    let (result, rig, feet_alone, input) = (under(&shoulders), under(&cmu), under(&feet), under(&bandai));
    assert!(
        (result - rig).abs() < 2.0 && (feet_alone - rig).abs() > 10.0,
        "shoulders {result}° under the line across on the old man's rig, his own {rig}°, with the feet alone \
         {feet_alone}°, the input's {input}°"
    );
    assert!((pitch(&shoulders) - pitch(&feet)).abs() < 0.5, "the feet moved with the shoulders");
}

#[test]
fn retarget_onto_another_rig_whose_rest_stands_alike_starts_from_the_rests() {
    // Another lab's rig (DAZ names) onto the CMU rig: both rests stand in a T-pose, so IK starts
    // from the input's turns from its rest, and not from the file's first pose.
    let test = "cli::retarget_onto_another_rig_whose_rest_stands_alike_starts_from_the_rests";
    let Some(cmu) = shared::shared_file(test, "data/cmu-xia-sample/old_13_000.bvh") else { return };
    let Some(daz) = shared::shared_file(test, "data/cmu-daz/08_01.bvh") else { return };
    let (out, stdout) = retarget("rests", &daz, cmu.to_str().unwrap(), "60");
    assert_eq!(bvh::read(&out).unwrap().skeleton, bvh::read(&cmu).unwrap().skeleton);
    assert!(stdout.contains("start     the input's own frames, turned from its rest pose onto the file's"), "{stdout}");
}

#[test]
fn retarget_onto_another_take_of_the_rig_follows_the_input() {
    // Another performer's file on the input's own rig: IK starts from the input's frames, so the
    // forearms' twist, which no canonical joint settles, is the input's own, and not what the other
    // file's first frame holds.
    let test = "cli::retarget_onto_another_take_of_the_rig_follows_the_input";
    let Some(walk) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk_normal_003.bvh")) else { return };
    let Some(wave) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_wave-both-hands_youthful_009.bvh")) else {
        return;
    };
    let (out, stdout) = retarget("take", &walk, wave.to_str().unwrap(), "30");
    assert!(stdout.contains("start     the input's own frames, as the file is of the input's rig"), "{stdout}");
    let (input, motion) = (bvh::read(&walk).unwrap(), bvh::read(&out).unwrap());
    assert_eq!(motion.skeleton.len(), input.skeleton.len());
    let frames = motion.frames().min(input.frames());
    let off = |name: &str| {
        let j = input.skeleton.find(name).unwrap();
        let sum: f32 = (0..frames).map(|f| input.pose(f).rotations[j].angle_between(motion.pose(f).rotations[j])).sum();
        (sum / frames as f32).to_degrees()
    };
    let (left, right) = (off("LowerArm_L"), off("LowerArm_R"));
    eprintln!("the forearms {left:.1}° and {right:.1}° off the input's");
    assert!(left < 5.0 && right < 5.0, "the forearms are {left}° and {right}° off the input's");
}

/// Blender imports what we export, and its joint positions are ours (opt-in: `MANIFOLD_BLENDER` is the
/// blender binary; `.ci/run` installs Debian's and sets it).
#[test]
fn blender_imports_exported_clips_with_our_joint_positions() {
    let test = "cli::blender_imports_exported_clips_with_our_joint_positions";
    let Ok(blender) = std::env::var("MANIFOLD_BLENDER") else {
        shared::not_run(test, "MANIFOLD_BLENDER is unset (the blender binary; apt-get install blender)");
        return;
    };
    let Some(bandai) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_run_feminine_002.bvh")) else { return };
    let Some(cmu) = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh") else { return };
    // And onto another take of the input's rig, from the input's own frames, and onto another rig.
    let Some(take) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk_normal_003.bvh")) else { return };
    let (take, rig) = (take.to_str().unwrap(), cmu.to_str().unwrap());
    for (name, source, onto) in [
        ("blender-source", &bandai, "source"),
        ("blender-canonical", &cmu, "canonical"),
        ("blender-take", &bandai, take),
        ("blender-rig", &bandai, rig),
    ] {
        let (out, _) = retarget(name, source, onto, "60");
        eprintln!("{name}: {}", blender::check(&blender, name, &out));
    }
    // Onto a rig made for motion in place (the CMU rig with its root's position channels taken
    // away, as three.js's pirouette.bvh has it): the root is given them back, and Blender reads that.
    let still = scratch("blender-still-rig").join("still.bvh");
    let text = std::fs::read_to_string(&cmu).unwrap();
    let (hierarchy, motion) = text.split_once("MOTION").unwrap();
    let hierarchy = hierarchy.replacen("CHANNELS 6 Xposition Yposition Zposition", "CHANNELS 3", 1);
    let mut lines = motion.trim_start().lines();
    let mut still_text = format!("{hierarchy}MOTION\n{}\n{}\n", lines.next().unwrap(), lines.next().unwrap());
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let values: Vec<&str> = line.split_whitespace().skip(3).collect();
        still_text.push_str(&values.join(" "));
        still_text.push('\n');
    }
    std::fs::write(&still, still_text).unwrap();
    assert!(!bvh::read(&still).unwrap().skeleton.joints.iter().any(|j| j.has_position()), "the rig stands still");
    let (out, _) = retarget("blender-in-place", &bandai, still.to_str().unwrap(), "60");
    let root = &bvh::read(&out).unwrap().skeleton.joints[0];
    assert_eq!(root.channels.len(), 6, "the root takes position channels: {:?}", root.channels);
    eprintln!("blender-in-place: {}", blender::check(&blender, "blender-in-place", &out));
}

#[test]
fn unknown_rigs_map_themselves_or_leave_a_template_that_makes_them_usable() {
    let test = "cli::unknown_rigs_map_themselves_or_leave_a_template_that_makes_them_usable";
    let Some(source) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk_active_002.bvh")) else { return };
    let dir = scratch("joint-map");
    let original = std::fs::read_to_string(&source).unwrap();
    // The same capture with joints renamed, so no built-in map matches: it maps itself, and says how.
    let renamed = dir.join("renamed.bvh");
    std::fs::write(&renamed, original.replace("JOINT Hips", "JOINT pelvis").replace("UpperLeg_L", "thigh_l")).unwrap();
    let out = dir.join("out.bvh");
    let run = manifold(&["retarget", renamed.to_str().unwrap(), "--out", out.to_str().unwrap(), "--onto", "source"]);
    let (stdout, stderr) = (text(&run.stdout), text(&run.stderr));
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("mapped from the rig itself") && stderr.contains("LeftUpLeg        ← \"thigh_l\""),
        "{stderr}"
    );
    assert!(stderr.contains("confidence 80 %"), "{stderr}");
    let trip: f64 =
        stdout.split("mean ").nth(1).and_then(|s| s.split(' ').next()).and_then(|s| s.parse().ok()).unwrap();
    assert!(trip < 0.5, "round trip {trip} cm:\n{stdout}");

    // Without a head by name it cannot be settled: the error says why and leaves a template in the
    // working directory with what was found filled in.
    let headless = dir.join("headless.bvh");
    std::fs::write(&headless, original.replace("JOINT Hips", "JOINT pelvis").replace("JOINT Head", "JOINT joint_12"))
        .unwrap();
    let run = manifold_in(&dir, &["retarget", "headless.bvh", "--out", "out.bvh"]);
    let stderr = text(&run.stderr);
    assert!(
        !run.status.success() && stderr.contains("no head") && stderr.contains("headless.joint-map.toml"),
        "{stderr}"
    );
    let map = dir.join("headless.joint-map.toml");
    let template = std::fs::read_to_string(&map).unwrap();
    let empty: Vec<&str> = template.lines().filter(|l| l.ends_with("= \"\"")).collect();
    assert_eq!(empty, ["Hips = \"\"", "Spine = \"\"", "Spine1 = \"\"", "Neck1 = \"\"", "Head = \"\""], "{template}");
    assert!(template.contains("LeftUpLeg = \"UpperLeg_L\""), "the limbs are filled in:\n{template}");
    let filled = template
        .replace("Hips = \"\"", "Hips = \"pelvis\"")
        .replace("Spine = \"\"", "Spine = \"Spine\"")
        .replace("Spine1 = \"\"", "Spine1 = \"Chest\"")
        .replace("Neck1 = \"\"", "Neck1 = \"Neck\"")
        .replace("Head = \"\"", "Head = \"joint_12\"");
    std::fs::write(&map, filled).unwrap();
    let run =
        manifold_in(&dir, &["retarget", "headless.bvh", "--out", "out.bvh", "--skeleton", "headless.joint-map.toml"]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert_eq!(bvh::read(&out).unwrap().skeleton.len(), 21);
    // A second failure leaves the finished template alone.
    let run = manifold_in(&dir, &["retarget", "headless.bvh", "--out", "out.bvh"]);
    assert!(text(&run.stderr).contains("no template written"), "{}", text(&run.stderr));
    assert!(std::fs::read_to_string(&map).unwrap().contains("Head = \"joint_12\""));
}

/// `manifold view` writes a page and a filmstrip; headless Chromium (Debian's, opt-in through
/// `MANIFOLD_CHROMIUM`, which `.ci/run` sets) opens the page from disk, advances frames and finds the
/// skeletons moving with no script errors.
#[test]
fn view_pages_play_in_headless_chromium() {
    let test = "cli::view_pages_play_in_headless_chromium";
    let Some(clip) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk-turn-left_active_002.bvh")) else {
        return;
    };
    let dir = scratch("view");
    let (retargeted, _) = retarget("view-retarget", &clip, "canonical", "60");
    let page = dir.join("view.html");
    let strip = dir.join("strip.png");
    let run = manifold(&[
        "view",
        clip.to_str().unwrap(),
        retargeted.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
        "--png",
        strip.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let film = tiny_skia::Pixmap::load_png(&strip).unwrap();
    assert_eq!((film.width(), film.height()), (8 * 200, 2 * 260));

    let Ok(chromium) = std::env::var("MANIFOLD_CHROMIUM") else {
        shared::not_run(&format!("{test} (browser part)"), "MANIFOLD_CHROMIUM is unset (Debian's chromium binary)");
        return;
    };
    let browser = |extra: &[&str], fragment: &str| open_in_chromium(&chromium, &dir, &page, extra, fragment);
    let dom = text(&browser(&["--dump-dom"], "selftest").stdout);
    let report = selftest_report(&dom);
    assert_eq!(report["errors"], serde_json::json!([]), "{report}");
    assert_eq!(report["clips"], 2, "{report}");
    assert_eq!(report["moved"], true, "the skeletons did not move between frames 0 and 10: {report}");
    assert!(report["lit"].as_u64().unwrap() > 100, "{report}");

    let shot = dir.join("shot.png");
    let run = browser(&["--window-size=1000,700", &format!("--screenshot={}", shot.display())], "selftest-frame10");
    assert!(shot.is_file(), "no screenshot: {}", text(&run.stderr));
    let image = tiny_skia::Pixmap::load_png(&shot).unwrap();
    let coloured = |rgb: [u8; 3]| {
        image
            .pixels()
            .iter()
            .filter(|p| {
                [p.red(), p.green(), p.blue()].iter().zip(rgb).all(|(a, b)| (i32::from(*a) - i32::from(b)).abs() < 30)
            })
            .count()
    };
    let palette = manifold_view::png::PALETTE;
    assert!(
        coloured(palette[0]) > 100 && coloured(palette[1]) > 100,
        "skeleton colours in the screenshot: {} and {}",
        coloured(palette[0]),
        coloured(palette[1])
    );
}

/// A new user's first command on a headless machine, with no `XDG_RUNTIME_DIR`: no Wayland error
/// on stderr, which reads as a failure though nothing failed.
#[test]
fn a_headless_machine_without_xdg_runtime_dir_starts_quietly() {
    let run = Command::new(env!("CARGO_BIN_EXE_manifold"))
        .args(["bench", "--filter", "no-such-benchmark"])
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    let stderr = text(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR") && !stderr.contains("error"), "stderr:\n{stderr}");
    assert!(stderr.contains("benchmarking on"), "it opened the device: {stderr}");
}

/// Opens a viewer page from disk in headless Chromium at `#fragment`, with its own profile.
fn open_in_chromium(chromium: &str, dir: &Path, page: &Path, extra: &[&str], fragment: &str) -> std::process::Output {
    let profile = dir.join(format!("profile-{}", fragment.len()));
    Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
        ])
        .args(["--no-first-run", "--disable-sync", "--disable-quic", "--virtual-time-budget=5000"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}#{fragment}", page.display()))
        .output()
        .expect("chromium runs")
}

/// The viewer's `#selftest` report from a dumped DOM.
fn selftest_report(dom: &str) -> serde_json::Value {
    let report = dom
        .split("<pre id=\"selftest\">")
        .nth(1)
        .and_then(|s| s.split("</pre>").next())
        .unwrap_or_else(|| panic!("no self-test report in the page:\n{dom}"));
    serde_json::from_str(report).unwrap()
}

/// Names from files reach viewer pages as text. A BVH file named as markup, in a folder whose path
/// holds `</script>`, is shown directly and through a prepared dataset's file list; in headless
/// Chromium neither page runs the names' handlers, the player still works, and the names read as
/// written. Joint names never reach the page.
#[test]
fn hostile_names_show_as_text_in_viewer_pages() {
    let test = "cli::hostile_names_show_as_text_in_viewer_pages";
    let Some(clip) = shared::shared_file(test, &format!("{BANDAI}/dataset-2_walk_normal_001.bvh")) else { return };
    let other = shared::shared_file(test, &format!("{BANDAI}/dataset-2_run_active_001.bvh")).unwrap();
    let dir = scratch("hostile-names");
    let mark = |n: u32| format!("<img src=x onerror=\"document.body.setAttribute('data-injected','{n}')\">");
    // The folder `a<` holds `script>...`: the dataset records the path `a</script>.../clip.bvh`.
    let folder = dir.join("clips").join("a<").join(format!("script>{}", mark(1)));
    std::fs::create_dir_all(&folder).unwrap();
    let stem = format!("walk{}", mark(2));
    let hostile = folder.join(format!("{stem}.bvh"));
    std::fs::copy(&clip, &hostile).unwrap();
    std::fs::copy(&other, dir.join("clips").join("run.bvh")).unwrap();
    let direct = dir.join("direct.html");
    let run = manifold(&["view", hostile.to_str().unwrap(), "--out", direct.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let data = dir.join("data.safetensors");
    let run = manifold(&["prepare", dir.join("clips").to_str().unwrap(), "--out", data.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(
        dataset::read(&data).unwrap().files.iter().any(|f| f.path.contains("</script>")),
        "the dataset's file list holds the hostile path"
    );
    let listed = dir.join("listed.html");
    let windows = ["view", data.to_str().unwrap(), "--windows", "0..2", "--out", listed.to_str().unwrap()];
    let run = manifold(&windows);
    assert!(run.status.success(), "{}", text(&run.stderr));

    let Ok(chromium) = std::env::var("MANIFOLD_CHROMIUM") else {
        shared::not_run(&format!("{test} (browser part)"), "MANIFOLD_CHROMIUM is unset (Debian's chromium binary)");
        return;
    };
    for page in [&direct, &listed] {
        let dom = text(&open_in_chromium(&chromium, &dir, page, &["--dump-dom"], "selftest").stdout);
        // A handler that ran would have set the attribute: `data-injected="1"` on the body.
        assert!(!dom.contains("data-injected=\""), "a name's handler ran in {}:\n{dom}", page.display());
        let report = selftest_report(&dom);
        assert_eq!(report["errors"], serde_json::json!([]), "{report}");
        assert_eq!(report["moved"], true, "{report}");
        // Text nodes come back from --dump-dom with `<` escaped: the name is there as text.
        let shown = stem.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
        assert!(dom.contains(&shown), "the name {stem:?} is not shown as text in {}", page.display());
    }
}

/// The released CAE imported into `dir`'s scratch folder as `holden.safetensors`, for `test`;
/// `None` (the test then does not run, and says so) where `MANIFOLD_SHARED` is unset.
fn imported_release(test: &str, dir: &str) -> Option<PathBuf> {
    let network = shared::shared_file(test, "data/holden-release/network_core.npz")?;
    let preprocess = shared::shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let model = scratch(dir).join("holden.safetensors");
    let run = manifold(&[
        "import-holden",
        network.to_str().unwrap(),
        preprocess.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    Some(model)
}

/// `eval --masks N` draws the corruption N times, the k-th from `--seed` + k: each draw's gain is
/// what a run with that seed reports, and the corrupted input's error is the same for every draw
/// (under dropout every value is off by its own size either way: the spec's seed-free check).
#[test]
fn eval_over_masks_reports_each_draw_as_its_own_seed_does() {
    let test = "cli::eval_over_masks_reports_each_draw_as_its_own_seed_does";
    let Some(model) = imported_release(test, "eval-masks") else { return };
    let clip = shared::shared_file(test, "data/cmu-xia-sample/old_13_000.bvh").unwrap();
    let other = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh").unwrap();
    let (model, clip, other) = (model.to_str().unwrap(), clip.to_str().unwrap(), other.to_str().unwrap());
    let eval = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["eval", "--model", model, clip, other, "--corrupt", "dropout:0.5", "--json"];
        args.extend(extra);
        let run = manifold(&args);
        assert!(run.status.success(), "{}", text(&run.stderr));
        serde_json::from_str(text(&run.stdout).trim()).unwrap()
    };
    let gain = |json: &serde_json::Value| {
        json["corrupted_input_mpjpe_cm"].as_f64().unwrap() / json["corrupted_mpjpe_cm"].as_f64().unwrap()
    };
    let over = eval(&["--seed", "3", "--masks", "3"]);
    let masks = &over["denoising_over_masks"];
    let draws = masks["draws"].as_array().unwrap_or_else(|| panic!("no draws in {over}"));
    assert_eq!(draws.len(), 3, "{masks}");
    let gains: Vec<f64> = draws.iter().map(|d| d["gain"].as_f64().unwrap()).collect();
    let files = over["files"].as_array().unwrap();
    for (k, draw) in draws.iter().enumerate() {
        let seed = (3 + k).to_string();
        let alone = eval(&["--seed", &seed]);
        assert_eq!(draw["seed"].as_u64(), Some(3 + k as u64), "{draw}");
        assert!((gains[k] - gain(&alone)).abs() < 1e-9, "draw {k}: {draw} against --seed {seed}: {alone}");
        let input = draw["corrupted_input_mpjpe_cm"].as_f64().unwrap();
        assert!((input - over["corrupted_input_mpjpe_cm"].as_f64().unwrap()).abs() < 1e-4, "{draw}");
        // Each clip's own gain at draw k is the one the run with that seed gives the clip.
        for (row, alone) in files.iter().zip(alone["files"].as_array().unwrap()) {
            let own = row["denoising_over_masks"]["gains"][k].as_f64().unwrap_or(f64::NAN);
            assert!((own - gain(alone)).abs() < 1e-9, "draw {k} of {}: {own} against {alone}", row["path"]);
        }
    }
    assert_eq!(files.len(), 2);
    for row in files {
        let own = &row["denoising_over_masks"];
        let g: Vec<f64> = own["gains"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(g.len(), 3, "{own}");
        assert_eq!(g[0], gain(row), "draw 0 is the clip's reported gain: {row}");
        let (lo, hi) = (g.iter().copied().fold(f64::MAX, f64::min), g.iter().copied().fold(f64::MIN, f64::max));
        assert_eq!((own["gain_min"].as_f64(), own["gain_max"].as_f64()), (Some(lo), Some(hi)), "{own}");
        assert!((own["gain_mean"].as_f64().unwrap() - g.iter().sum::<f64>() / 3.0).abs() < 1e-12, "{own}");
    }
    assert_ne!(files[0]["denoising_over_masks"]["gains"], files[1]["denoising_over_masks"]["gains"]);
    assert!(gains[0] != gains[1] && gains[1] != gains[2], "the draws are one mask: {gains:?}");
    let mean = gains.iter().sum::<f64>() / 3.0;
    assert!((masks["gain_mean"].as_f64().unwrap() - mean).abs() < 1e-9, "{masks}");
    let (lo, hi) = (gains.iter().copied().fold(f64::MAX, f64::min), gains.iter().copied().fold(f64::MIN, f64::max));
    assert_eq!((masks["gain_min"].as_f64(), masks["gain_max"].as_f64()), (Some(lo), Some(hi)), "{masks}");
    // One draw, the default, adds nothing; a count of 0, or masks without a corruption, is refused.
    let one = eval(&[]);
    assert!(one.get("denoising_over_masks").is_none() && one["files"][0].get("denoising_over_masks").is_none());
    let refused = |args: &[&str]| {
        let mut all = vec!["eval", "--model", model, clip];
        all.extend(args);
        let run = manifold(&all);
        assert!(!run.status.success(), "{all:?} ran");
        text(&run.stderr)
    };
    let zero = refused(&["--corrupt", "dropout:0.5", "--masks", "0"]);
    assert!(zero.contains("--masks"), "{zero}");
    let bare = refused(&["--masks", "2"]);
    assert!(bare.contains("--corrupt"), "{bare}");
    // A corruption the seed does not change would give N copies of one draw.
    for fixed in ["stepped:24", "missing-joint:LeftHand", "dropout:0"] {
        let same = refused(&["--corrupt", fixed, "--masks", "2"]);
        assert!(same.contains(fixed) && same.contains("every seed"), "{fixed}: {same}");
        let run = manifold(&["eval", "--model", model, clip, "--corrupt", fixed, "--masks", "1", "--json"]);
        assert!(run.status.success(), "{fixed} with one draw: {}", text(&run.stderr));
    }
}

/// `eval --group TEXT` reports the clips whose names contain TEXT, and the rest, each weighted by
/// frames as the totals are: a group of one clip is that clip's row, a group of every clip is the
/// totals. A group no input is in is refused before the model is read.
#[test]
fn eval_reports_groups_of_clips_by_file_name() {
    let test = "cli::eval_reports_groups_of_clips_by_file_name";
    let Some(model) = imported_release(test, "eval-groups") else { return };
    let old = shared::shared_file(test, "data/cmu-xia-sample/old_13_000.bvh").unwrap();
    let neutral = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh").unwrap();
    let (model, old, neutral) = (model.to_str().unwrap(), old.to_str().unwrap(), neutral.to_str().unwrap());
    let run = manifold(&[
        "eval",
        "--model",
        model,
        old,
        neutral,
        "--corrupt",
        "dropout:0.5",
        "--json",
        "--group",
        "old_",
        "--group",
        "_000",
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let json: serde_json::Value = serde_json::from_str(text(&run.stdout).trim()).unwrap();
    let groups = json["groups"].as_array().unwrap_or_else(|| panic!("no groups in {json}"));
    // "old_", then "_000", then the rest: neutral is in "_000", so no clip is left over.
    assert_eq!(groups.len(), 2, "{groups:?}");
    let (one, all) = (&groups[0], &groups[1]);
    assert_eq!((one["name"].as_str(), one["clips"].as_u64()), (Some("old_"), Some(1)), "{one}");
    assert_eq!((all["name"].as_str(), all["clips"].as_u64()), (Some("_000"), Some(2)), "{all}");
    let files = json["files"].as_array().unwrap();
    let file = files.iter().find(|f| f["path"].as_str().unwrap().ends_with("old_13_000.bvh")).unwrap();
    let close = |a: &serde_json::Value, b: &serde_json::Value, key: &str| {
        let (a, b) = (a[key].as_f64().unwrap_or(f64::NAN), b[key].as_f64().unwrap_or(f64::NAN));
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{key}: {a} against {b}");
    };
    for key in ["mpjpe_cm", "mpjpe_world_cm", "bone_length_error_cm", "corrupted_input_mpjpe_cm", "corrupted_mpjpe_cm"]
    {
        close(one, file, key);
        close(all, &json, key);
    }
    assert_eq!(all["frames"], json["frames"]);
    let gain = json["corrupted_input_mpjpe_cm"].as_f64().unwrap() / json["corrupted_mpjpe_cm"].as_f64().unwrap();
    assert!((all["denoising_gain"].as_f64().unwrap() - gain).abs() < 1e-9, "{all}");
    // The rest is reported where a clip is in no group, and the text names each group.
    let run = manifold(&["eval", "--model", model, old, neutral, "--group", "old_"]);
    let said = text(&run.stdout);
    assert!(run.status.success() && said.contains("group \"old_\"") && said.contains("the rest"), "{said}");
    assert!(!said.contains("denoising"), "no corruption, no gain: {said}");
    // A mistyped group is refused, naming it, before the model is read.
    let run = manifold(&["eval", "--model", "nowhere.safetensors", old, neutral, "--group", "angry_"]);
    let said = text(&run.stderr);
    assert!(!run.status.success() && said.contains("--group \"angry_\"") && !said.contains("nowhere"), "{said}");
    assert!(said.contains("as `--group 08_` takes") && !said.contains("  "), "one sentence, spaced once: {said}");
}

/// The released CAE, imported and evaluated through our features, lands on the independent numpy
/// calibration (`data/cmu-xia-sample/README.md`): root-local error, world error, foot skating in and
/// out, and the mask-free corrupted error.
#[test]
fn eval_of_the_imported_release_matches_the_calibration() {
    let test = "cli::eval_of_the_imported_release_matches_the_calibration";
    let Some(model) = imported_release(test, "eval") else { return };
    let dir = model.parent().unwrap().to_path_buf();
    // (clip, root-local, world, skating in, skating out, corrupted) in cm
    let eval = |clips: &[&Path]| -> serde_json::Value {
        let mut args = vec!["eval", "--model", model.to_str().unwrap(), "--corrupt", "dropout:0.5", "--json"];
        args.extend(clips.iter().map(|c| c.to_str().unwrap()));
        let run = manifold(&args);
        assert!(run.status.success(), "{}", text(&run.stderr));
        serde_json::from_str(text(&run.stdout).trim()).unwrap()
    };
    let mut alone = Vec::new();
    for (name, clean, world, skate_in, skate_out, corrupted) in
        [("neutral_01_000", 1.64, 25.6, 0.13, 0.54, 14.0), ("old_13_000", 2.46, 17.6, 0.20, 0.65, 15.1)]
    {
        let clip = shared::shared_file(test, &format!("data/cmu-xia-sample/{name}.bvh")).unwrap();
        let json = eval(&[&clip]);
        alone.push((clip, json.clone()));
        let get = |key: &str| json[key].as_f64().unwrap_or_else(|| panic!("no {key} in {json}"));
        eprintln!("{name}: {json}");
        assert!((get("mpjpe_cm") - clean).abs() < 0.1, "{name}: {json}");
        assert!((get("mpjpe_world_cm") - world).abs() < 1.0, "{name}: {json}");
        assert!((get("foot_skate_input_cm_per_frame") - skate_in).abs() < 0.02, "{name}: {json}");
        assert!((get("foot_skate_cm_per_frame") - skate_out).abs() < 0.05, "{name}: {json}");
        assert!((get("corrupted_input_mpjpe_cm") - corrupted).abs() < 0.2, "{name}: {json}");
        assert!(get("corrupted_mpjpe_cm") < corrupted / 3.0, "{name}: projection cuts the corruption 3×: {json}");
    }
    // Both clips in one call: each clip's row under "files" is its own evaluation's figures, and
    // the totals are their frame-weighted means.
    let both = eval(&[&alone[0].0, &alone[1].0]);
    let rows = both["files"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{both}");
    for key in [
        "mpjpe_cm",
        "mpjpe_world_cm",
        "bone_length_error_cm",
        "yaw_velocity_error_deg_per_frame",
        "root_drift_cm_per_frame",
        "yaw_drift_deg_per_frame",
    ] {
        let mut weighted = 0.0;
        for ((clip, json), row) in alone.iter().zip(rows) {
            assert_eq!(row["path"].as_str().unwrap(), clip.to_str().unwrap());
            assert_eq!(row["frames"], json["frames"]);
            assert!((row[key].as_f64().unwrap() - json[key].as_f64().unwrap()).abs() < 1e-9, "{key}: {row} {json}");
            weighted += row[key].as_f64().unwrap() * row["frames"].as_f64().unwrap();
        }
        let mean = weighted / both["frames"].as_f64().unwrap();
        assert!((both[key].as_f64().unwrap() - mean).abs() < 1e-9, "{key}: {both}");
    }
    // The bone-length error by bone, each named by the joint it ends at: their mean is the total.
    let bones: Vec<f64> = both["joints"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["joint"] != "Hips")
        .map(|j| j["bone_length_error_cm"].as_f64().unwrap_or_else(|| panic!("no bone error in {j}")))
        .collect();
    assert_eq!((bones.len(), &both["joints"][0]["bone_length_error_cm"]), (20, &serde_json::Value::Null));
    let total = both["bone_length_error_cm"].as_f64().unwrap();
    assert!((bones.iter().sum::<f64>() / 20.0 - total).abs() < 1e-6, "{bones:?} against {total}");
    // The drift is the steady part of the velocity error, so no more than it. The released model
    // walks both clips too slowly: its drift is forward and negative (measured −0.31 and −0.36
    // cm/frame of 0.32 and 0.37), which is most of their world error.
    for row in rows {
        let f = |key: &str| row[key].as_f64().unwrap_or_else(|| panic!("no {key} in {row}"));
        let xz: Vec<f64> =
            row["root_drift_xz_cm_per_frame"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap()).collect();
        assert!((xz[0].hypot(xz[1]) - f("root_drift_cm_per_frame")).abs() < 1e-9, "{row}");
        assert!(f("root_drift_cm_per_frame") <= f("root_velocity_error_cm_per_frame") + 1e-9, "{row}");
        assert!(f("yaw_drift_deg_per_frame") <= f("yaw_velocity_error_deg_per_frame") + 1e-9, "{row}");
        assert!(xz[1] < -0.2 && xz[0].abs() < 0.1, "{row}");
    }
    // The error joint by joint: 21 joints whose mean is the root-local error, each no less than its
    // fixed offset and no more than that plus what is left. The released model on CMU rigs, the
    // skeleton it was trained on, puts the joints where they are: its fixed offsets are small
    // (measured 0.82 cm against 1.94 in all).
    let joints = both["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 21, "{both}");
    assert_eq!(joints[0]["joint"], "Hips");
    let f = |v: &serde_json::Value, key: &str| v[key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}"));
    let mean = joints.iter().map(|j| f(j, "mpjpe_cm")).sum::<f64>() / 21.0;
    assert!((mean - f(&both, "mpjpe_cm")).abs() < 1e-6, "{both}");
    for j in joints {
        let o =
            j["fixed_offset_cm"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
        let (all, rest) = (f(j, "mpjpe_cm"), f(j, "mpjpe_less_fixed_offset_cm"));
        assert!(o <= all + 1e-6 && all <= o + rest + 1e-6, "{j}");
    }
    assert!(
        f(&both, "fixed_offset_cm") < 1.0 && f(&both, "mpjpe_less_fixed_offsets_cm") < f(&both, "mpjpe_cm"),
        "{both}"
    );

    // The first clip's corruption is drawn from the same seed either way (the i-th from seed + i).
    let (row, json) = (&rows[0], &alone[0].1);
    assert!((row["corrupted_mpjpe_cm"].as_f64().unwrap() - json["corrupted_mpjpe_cm"].as_f64().unwrap()).abs() < 1e-9);

    // reconstruct writes the projection and, with a corruption, the corrupted clip.
    let clip = shared::shared_file(test, "data/cmu-xia-sample/old_13_000.bvh").unwrap();
    let out = dir.join("denoised.bvh");
    let run = manifold(&[
        "reconstruct",
        "--model",
        model.to_str().unwrap(),
        "--input",
        clip.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--corrupt",
        "dropout:0.5",
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let (a, b) = (bvh::read(&out).unwrap(), bvh::read(&dir.join("denoised.corrupted.bvh")).unwrap());
    assert_eq!((a.skeleton.len(), a.frames()), (b.skeleton.len(), b.frames()));
    assert_eq!(a.skeleton, bvh::read(&clip).unwrap().skeleton);

    // A damaged model is an error naming it.
    let broken = dir.join("broken.safetensors");
    std::fs::write(&broken, &std::fs::read(&model).unwrap()[..1000]).unwrap();
    let run = manifold(&["eval", "--model", broken.to_str().unwrap(), clip.to_str().unwrap()]);
    assert!(!run.status.success() && text(&run.stderr).contains("broken.safetensors"), "{}", text(&run.stderr));
}

/// `train cae` on the embedded synthetic walks: a checkpoint, its loss curve and log; Ctrl-C stops it
/// cleanly with a checkpoint that `--resume` continues; `manifold eval` uses the result.
#[test]
fn train_writes_checkpoints_stops_on_ctrl_c_and_resumes() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("train");
    let out = dir.join("cae.safetensors");
    let mut child = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["cae", "--epochs", "40", "--batch", "8", "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("train runs");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut seen = Vec::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        seen.push(line.clone());
        if line.starts_with("epoch   1") {
            break;
        }
    }
    assert!(seen.iter().any(|l| l.starts_with("epoch   1")), "no first epoch:\n{}", seen.join("\n"));
    let kill = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let rest: Vec<String> = lines.map(|l| l.unwrap()).collect();
    let status = child.wait().unwrap();
    assert!(status.success(), "train did not exit cleanly after Ctrl-C: {rest:?}");
    let said = rest.join("\n");
    assert!(said.contains("interrupted: wrote") && said.contains("--resume"), "{said}");
    let stopped = manifold_model::Checkpoint::read(&out).unwrap();
    assert!(stopped.meta["epoch"].parse::<u64>().unwrap() >= 1);
    assert!(dir.join("cae.loss.png").is_file() && dir.join("cae.log.csv").is_file());

    // Resume to the end of the next epoch, at a lower learning rate.
    let epochs = (stopped.meta["epoch"].parse::<u64>().unwrap() + 1).to_string();
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args([
            "cae",
            "--epochs",
            &epochs,
            "--batch",
            "8",
            "--out",
            out.to_str().unwrap(),
            "--resume",
            out.to_str().unwrap(),
            "--lr",
            "5e-4",
            "--lr-decay",
            "0.5",
        ])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    let said = text(&run.stdout);
    assert!(
        said.contains("resuming at epoch")
            && said.contains("lr 1e-3 → 5e-4 from here on, decay 1 → 0.5 an epoch from here on"),
        "{said}"
    );
    // The epoch trained at 5e-4, and the checkpoint holds the next epoch's rate, halved.
    let resumed = manifold_model::Checkpoint::read(&out).unwrap();
    assert_eq!((resumed.meta["lr"].as_str(), resumed.meta["lr_decay"].as_str()), ("0.00025", "0.5"));
    let log = std::fs::read_to_string(dir.join("cae.log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + epochs.parse::<usize>().unwrap(), "one log line per epoch:\n{log}");
    assert!(log.starts_with("epoch,step,train_loss,validation_loss,seconds,lr\n"), "{log}");
    assert!(log.lines().last().unwrap().ends_with(",0.0005"), "the last epoch's rate is logged:\n{log}");
    // Beside the last checkpoint, NAME.best.safetensors holds the epoch of lowest validation loss,
    // through the interruption and the resume.
    let rows: Vec<Vec<f64>> = log.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let lowest = rows.iter().min_by(|a, b| a[3].total_cmp(&b[3])).unwrap();
    let best = manifold_model::Checkpoint::read(&dir.join("cae.best.safetensors")).unwrap();
    assert_eq!(best.meta["epoch"], format!("{}", lowest[0]), "the best checkpoint's epoch, of:\n{log}");
    assert!(
        text(&run.stdout).contains(&format!("at epoch {}: ", lowest[0])),
        "train did not say where the best is: {}",
        text(&run.stdout)
    );

    // Υ trains through this CAE and Γ beside it; Υ without a CAE is an error that says what to give.
    let run = Command::new(env!("CARGO_BIN_EXE_train")).args(["regressor"]).output().unwrap();
    assert!(!run.status.success() && text(&run.stderr).contains("--cae"), "{}", text(&run.stderr));
    for (job, extra) in [("regressor", vec!["--cae", out.to_str().unwrap()]), ("footstepper", vec![])] {
        let path = dir.join(format!("{job}.safetensors"));
        let run = Command::new(env!("CARGO_BIN_EXE_train"))
            .args([job, "--epochs", "1", "--batch", "8", "--out", path.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap();
        assert!(run.status.success(), "train {job}: {}", text(&run.stderr));
        assert_eq!(manifold_model::Checkpoint::read(&path).unwrap().arch, job);
        assert!(dir.join(format!("{job}.loss.png")).is_file(), "train {job} wrote no loss curve");
    }

    // --arch names an architecture exactly: `6` is not one, and the CAE's own must match.
    for (arch, complaint) in [("6", "invalid value '6'"), ("2015", "but the CAE in")] {
        let run = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["regressor", "--epochs", "1", "--arch", arch, "--cae", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!run.status.success() && text(&run.stderr).contains(complaint), "--arch {arch}: {}", text(&run.stderr));
    }

    // A checkpoint resumes only its own kind of training.
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["footstepper", "--epochs", "1", "--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success() && text(&run.stderr).contains("does not resume"), "{}", text(&run.stderr));

    // --spare-root-motion keeps the root-motion channels out of the input dropout: the checkpoint
    // records it and a resume keeps it; it is refused for another network and for a run without it.
    let spared = dir.join("spared.safetensors");
    for epochs in ["1", "2"] {
        let mut args = vec!["cae", "--epochs", epochs, "--batch", "8", "--out", spared.to_str().unwrap()];
        args.extend(if epochs == "1" { ["--spare-root-motion"] } else { ["--resume"] });
        if epochs == "2" {
            args.push(spared.to_str().unwrap());
        }
        let run = Command::new(env!("CARGO_BIN_EXE_train")).args(&args).output().unwrap();
        assert!(run.status.success(), "{args:?}: {}", text(&run.stderr));
        assert!(text(&run.stdout).contains("the input dropout spares the root motion"), "{}", text(&run.stdout));
        let meta = manifold_model::Checkpoint::read(&spared).unwrap().meta;
        assert_eq!((meta["epoch"].as_str(), meta["input_dropout_spares"].as_str()), (epochs, "root_motion"));
    }
    assert_eq!(manifold_model::Checkpoint::read(&out).unwrap().meta["input_dropout_spares"], "none");
    for (args, complaint) in [
        (vec!["footstepper", "--spare-root-motion"], "it is for `train cae`"),
        (vec!["cae", "--spare-root-motion", "--resume", out.to_str().unwrap()], "cannot join it"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_train")).args(&args).args(["--epochs", "9"]).output().unwrap();
        let said = text(&run.stderr);
        assert!(!run.status.success() && said.contains(complaint), "{args:?}: {said}");
    }

    // --input-dropout sets the denoising corruption alone: recorded, kept by a resume that leaves
    // it out or gives the same rate, refused for another network, out of range, or another rate.
    let rated = dir.join("rated.safetensors");
    for (epochs, flag) in [("1", Some("0.5")), ("2", None)] {
        let mut args = vec!["cae", "--epochs", epochs, "--batch", "8", "--out", rated.to_str().unwrap()];
        if let Some(rate) = flag {
            args.extend(["--input-dropout", rate]);
        } else {
            args.extend(["--resume", rated.to_str().unwrap()]);
        }
        let run = Command::new(env!("CARGO_BIN_EXE_train")).args(&args).output().unwrap();
        assert!(run.status.success(), "{args:?}: {}", text(&run.stderr));
        assert!(text(&run.stdout).contains("the input dropout drops 0.5"), "{}", text(&run.stdout));
        let meta = manifold_model::Checkpoint::read(&rated).unwrap().meta;
        assert_eq!((meta["epoch"].as_str(), meta["input_dropout_rate"].as_str()), (epochs, "0.5"));
    }
    assert!(!manifold_model::Checkpoint::read(&out).unwrap().meta.contains_key("input_dropout_rate"));
    for (args, complaint) in [
        (vec!["footstepper", "--input-dropout", "0.5"], "it is for `train cae`"),
        (vec!["cae", "--input-dropout", "1"], "must be in [0, 1)"),
        (vec!["cae", "--input-dropout", "0.3", "--resume", rated.to_str().unwrap()], "cannot join it"),
        (vec!["cae", "--input-dropout", "0.5", "--resume", out.to_str().unwrap()], "cannot join it"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_train")).args(&args).args(["--epochs", "9"]).output().unwrap();
        let said = text(&run.stderr);
        assert!(!run.status.success() && said.contains(complaint), "{args:?}: {said}");
    }

    // --bone-weight, then --bone-pass clean, join a resumed run from there on and are recorded
    // (the training pass, the default, is not written); both are refused for the foot-contact
    // network, the weight out of range and the clean pass without a weight.
    let on_clean = "at weight 2, on a clean pass of each batch";
    for (epoch, flag, value, changed, banner, pass) in [
        ("3", "--bone-weight", "2", "bone weight 0 → 2 from here on", "at weight 2", None),
        ("4", "--bone-pass", "clean", "bone pass training → clean from here on", on_clean, Some("clean")),
    ] {
        let args = ["cae", "--epochs", epoch, "--batch", "8", flag, value, "--resume", spared.to_str().unwrap()];
        let run = Command::new(env!("CARGO_BIN_EXE_train"))
            .args(args)
            .args(["--out", spared.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(run.status.success(), "{args:?}: {}", text(&run.stderr));
        let said = text(&run.stdout);
        assert!(said.contains(changed) && said.contains(banner), "{said}");
        let meta = manifold_model::Checkpoint::read(&spared).unwrap().meta;
        assert_eq!((meta["epoch"].as_str(), meta["bone_weight"].as_str()), (epoch, "2"));
        assert_eq!(meta.get("bone_pass").map(String::as_str), pass, "{args:?}");
    }
    for (args, complaint) in [
        (vec!["footstepper", "--bone-weight", "1"], "outputs a gait, not a pose"),
        (vec!["cae", "--bone-weight=-1"], "must be in [0, 1000]"),
        (vec!["cae", "--bone-weight", "NaN"], "must be in [0, 1000]"),
        (vec!["footstepper", "--bone-pass", "clean"], "foot-contact network"),
        (vec!["cae", "--bone-pass", "clean"], "give --bone-weight W too"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_train")).args(&args).args(["--epochs", "9"]).output().unwrap();
        let said = text(&run.stderr);
        assert!(!run.status.success() && said.contains(complaint), "{args:?}: {said}");
    }

    // Windows an earlier build's features computed are not trained on; the refusal names the file.
    let earlier = dir.join("earlier.safetensors");
    let data = dataset::Dataset { features_version: 1, ..dataset::synthetic(&dataset::PrepareOptions::default()) };
    dataset::write(&data, &earlier).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args([
            "cae",
            "--epochs",
            "1",
            "--data",
            earlier.to_str().unwrap(),
            "--out",
            dir.join("no.safetensors").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let said = text(&run.stderr);
    assert!(
        !run.status.success() && said.contains("earlier.safetensors") && said.contains("prepare it again"),
        "{said}"
    );
    assert!(!dir.join("no.safetensors").exists(), "a refused run wrote a checkpoint");

    // Data normalised otherwise (another set of clips) does not resume the run, and the refusal
    // names --fine-tune: a new run there from the trained network, normalised as it was, at 0.3
    // of the rate its checkpoint ended with and at its decay.
    let elsewhere = dir.join("elsewhere.safetensors");
    let base = dataset::synthetic(&dataset::PrepareOptions::default());
    dataset::write(&dataset::Dataset { mean: base.mean.iter().map(|m| m + 0.25).collect(), ..base }, &elsewhere)
        .unwrap();
    let tuned = dir.join("tuned.safetensors");
    let from = |flags: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["cae", "--batch", "8", "--data", elsewhere.to_str().unwrap()])
            .args(["--out", tuned.to_str().unwrap()])
            .args(flags)
            .output()
            .unwrap()
    };
    let run = from(&["--epochs", "1", "--resume", out.to_str().unwrap()]);
    let said = text(&run.stderr);
    assert!(!run.status.success() && said.contains("normalisation differs") && said.contains("--fine-tune"), "{said}");
    let run = from(&["--epochs", "1", "--resume", out.to_str().unwrap(), "--fine-tune", out.to_str().unwrap()]);
    assert!(!run.status.success() && text(&run.stderr).contains("cannot be used with"), "{}", text(&run.stderr));
    let run = from(&["--epochs", "1", "--fine-tune", out.to_str().unwrap()]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(
        text(&run.stdout).contains("fine-tuning")
            && text(&run.stdout).contains("lr 7.5e-5 × 0.5")
            && text(&run.stdout).contains("lr 0.3 × its last, 2.5e-4"),
        "{}",
        text(&run.stdout)
    );
    let (trained, tuned) =
        (manifold_model::Checkpoint::read(&out).unwrap(), manifold_model::Checkpoint::read(&tuned).unwrap());
    assert_eq!(
        (tuned.meta["epoch"].as_str(), tuned.meta["lr"].as_str()),
        ("1", "0.0000375"),
        "one epoch, decayed once"
    );
    assert!(tuned.mean == trained.mean && tuned.std == trained.std, "the network's normalisation, not the new data's");
    assert!(tuned.params.iter().zip(&trained.params).any(|(t, p)| t.data != p.data), "the network did not train");
    assert!(dir.join("tuned.best.safetensors").is_file());
    // A model that records no run (an imported one) is fine-tuned at a rate the user gives.
    let mut imported = manifold_model::Checkpoint::read(&out).unwrap();
    imported.meta.remove("lr");
    let imported_path = dir.join("imported.safetensors");
    imported.write(&imported_path).unwrap();
    let run = from(&["--epochs", "1", "--fine-tune", imported_path.to_str().unwrap()]);
    assert!(!run.status.success() && text(&run.stderr).contains("give --lr"), "{}", text(&run.stderr));
    // The fine-tuned run resumes on the data it is fine-tuned on, and on no other.
    let tuned = dir.join("tuned.safetensors");
    let run = from(&["--resume", tuned.to_str().unwrap(), "--epochs", "2"]);
    assert!(run.status.success() && text(&run.stdout).contains("resuming at epoch 2"), "{}", text(&run.stderr));
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["cae", "--epochs", "2", "--batch", "8", "--out", tuned.to_str().unwrap()])
        .args(["--resume", tuned.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success() && text(&run.stderr).contains("normalisation differs"), "{}", text(&run.stderr));
    // --keep-adam goes on with the checkpoint's Adam: its moments' step count carries on, where a
    // fresh Adam's starts again. A model without Adam's state, and the flag alone, are refused.
    let kept = dir.join("kept.safetensors");
    let keep = |flags: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_train"))
            .args(["cae", "--epochs", "1", "--batch", "8", "--data", elsewhere.to_str().unwrap()])
            .args(["--out", kept.to_str().unwrap()])
            .args(flags)
            .output()
            .unwrap()
    };
    let run = keep(&["--fine-tune", out.to_str().unwrap(), "--keep-adam"]);
    assert!(run.status.success() && text(&run.stdout).contains("with its Adam"), "{}", text(&run.stderr));
    assert!(!text(&run.stdout).contains("× its last"), "a kept Adam's rate is the checkpoint's: {}", text(&run.stdout));
    assert!(!text(&run.stderr).contains("warning: --keep-adam"), "the same windows: {}", text(&run.stderr));
    let steps = |c: &manifold_model::Checkpoint| c.meta["step"].parse::<u64>().unwrap();
    // The fine-tuned run above, resumed to two epochs, counts each epoch's steps.
    let (trained, tuned) =
        (manifold_model::Checkpoint::read(&out).unwrap(), manifold_model::Checkpoint::read(&tuned).unwrap());
    let kept_run = manifold_model::Checkpoint::read(&kept).unwrap();
    let per_epoch = steps(&tuned) / 2;
    assert_eq!(steps(&kept_run), steps(&trained) + per_epoch, "{:?} after {:?}", kept_run.meta, trained.meta);
    assert_eq!(kept_run.meta["epoch"], "1");
    assert_eq!(kept_run.meta["lr"], "0.000125", "a kept Adam goes on at the checkpoint's rate, decayed once");
    let mut finished = trained.clone();
    finished.adam = None;
    let finished_path = dir.join("finished.safetensors");
    finished.write(&finished_path).unwrap();
    let run = keep(&["--fine-tune", finished_path.to_str().unwrap(), "--keep-adam"]);
    let said = text(&run.stderr);
    assert!(!run.status.success() && said.contains("finished.safetensors") && said.contains("no Adam state"), "{said}");
    let run = keep(&["--keep-adam"]);
    assert!(!run.status.success() && text(&run.stderr).contains("--fine-tune"), "{}", text(&run.stderr));
    // Windows the network fits far worse than its own run's (the poses four times as large) warn
    // against a kept Adam, and train.
    let base = dataset::synthetic(&dataset::PrepareOptions::default());
    let far = dir.join("far.safetensors");
    dataset::write(&dataset::Dataset { windows: base.windows.iter().map(|x| x * 4.0).collect(), ..base }, &far)
        .unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(["cae", "--epochs", "1", "--batch", "8", "--data", far.to_str().unwrap()])
        .args(["--out", kept.to_str().unwrap(), "--fine-tune", out.to_str().unwrap(), "--keep-adam"])
        .output()
        .unwrap();
    let said = text(&run.stderr);
    assert!(
        run.status.success() && said.contains("warning: --keep-adam") && said.contains("× its own run's last"),
        "{said}"
    );

    // The trained model evaluates, and one from before the features version was recorded says
    // which clips it reads unlike its training windows.
    let Some(clip) = shared::shared_file(
        "cli::train_writes_checkpoints_stops_on_ctrl_c_and_resumes",
        &format!("{BANDAI}/dataset-2_walk_normal_001.bvh"),
    ) else {
        return;
    };
    let run = manifold(&["eval", "--model", out.to_str().unwrap(), clip.to_str().unwrap(), "--json"]);
    assert!(
        run.status.success() && !text(&run.stderr).contains("trained on windows in features"),
        "{}",
        text(&run.stderr)
    );
    let mut unrecorded = manifold_model::Checkpoint::read(&out).unwrap();
    unrecorded.meta.remove(manifold_model::checkpoint::FEATURES_VERSION_KEY);
    // Trained on the synthetic walks, whose toes are joints, it would not warn; on an automatic map it does.
    unrecorded.meta.insert("joint_map".into(), "auto".into());
    let old = dir.join("unrecorded.safetensors");
    unrecorded.write(&old).unwrap();
    let run = manifold(&["eval", "--model", old.to_str().unwrap(), clip.to_str().unwrap(), "--json"]);
    let said = text(&run.stderr);
    assert!(run.status.success() && said.contains("warning: ") && said.contains("unrecorded.safetensors"), "{said}");
    assert!(said.contains("trained on windows in features 1") && said.contains("toe joints"), "{said}");
}

/// `train` killed with SIGKILL at 20 seeded moments, some inside a checkpoint write (held open by
/// `MANIFOLD_WRITE_PAUSE_MS`), and resumed each time: after every kill the checkpoint loads and
/// holds at least every epoch the killed process reported; the run then finishes with the
/// uninterrupted run's losses, bit for bit. Γ trains here because it is small: the loop and the
/// checkpoint code are every network's. Its rate decays every epoch, so the resumes also keep the
/// schedule.
#[test]
fn train_survives_kill_9_at_any_moment() {
    use std::io::{BufRead, BufReader};
    use std::sync::{Arc, Mutex};
    let dir = scratch("kill9");
    let args = |out: &Path| {
        let out = out.to_str().unwrap().to_string();
        ["footstepper", "--epochs", "30", "--batch", "8", "--seed", "7", "--lr-decay", "0.9", "--out"]
            .map(String::from)
            .to_vec()
            .into_iter()
            .chain([out])
    };
    let reference = dir.join("reference.safetensors");
    let run = Command::new(env!("CARGO_BIN_EXE_train")).args(args(&reference)).output().unwrap();
    assert!(run.status.success(), "{}", text(&run.stderr));
    // epoch, step, training and validation loss and rate of every epoch; not the seconds.
    let losses = |log: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(log).unwrap();
        let row = |l: &str| -> String {
            l.split(',').enumerate().filter(|&(k, _)| k != 4).map(|(_, v)| v).collect::<Vec<_>>().join(",")
        };
        text.lines().skip(1).map(row).collect()
    };
    let want = losses(&dir.join("reference.log.csv"));
    assert_eq!(want.len(), 30);

    let out = dir.join("run.safetensors");
    // A process killed inside a write leaves its own temporary file, named with its pid.
    let temp_of = |pid: u32| dir.join(format!(".run.safetensors.{pid}.tmp"));
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let (mut kills, mut inside_writes, mut last_step) = (0, 0, 0u64);
    let finished = loop {
        let mut command = Command::new(env!("CARGO_BIN_EXE_train"));
        command.args(args(&out)).env("MANIFOLD_WRITE_PAUSE_MS", "600");
        if out.exists() {
            command.args(["--resume", out.to_str().unwrap()]);
        }
        let mut child =
            command.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::null()).spawn().unwrap();
        let reported = Arc::new(Mutex::new(0u64));
        let seen = reported.clone();
        let stdout = child.stdout.take().unwrap();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(epoch) = line.strip_prefix("epoch").and_then(|r| r.split_whitespace().next()) {
                    *seen.lock().unwrap() = epoch.parse().unwrap();
                }
            }
        });
        if kills == 20 {
            let status = child.wait().unwrap();
            reader.join().unwrap();
            break status;
        }
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        // Most kills land at a random moment. Every fourth waits until a checkpoint write is under
        // way (its temporary file exists, held there for 600 ms) and lands inside it, however long
        // this machine takes to start the GPU and reach the first write.
        let (within_write, wait_ms) = if kills % 4 == 3 { (true, 300_000) } else { (false, 300 + state % 2700) };
        let deadline = std::time::Instant::now() + std::time::Duration::from_millis(wait_ms);
        while std::time::Instant::now() < deadline
            && child.try_wait().unwrap().is_none()
            && !(within_write && temp_of(child.id()).exists())
        {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        if let Some(status) = child.try_wait().unwrap() {
            reader.join().unwrap();
            break status;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        reader.join().unwrap();
        kills += 1;
        if temp_of(child.id()).exists() {
            inside_writes += 1;
        }
        if out.exists() {
            let checkpoint = manifold_model::Checkpoint::read(&out)
                .unwrap_or_else(|e| panic!("after kill {kills} the checkpoint does not load: {e}"));
            let (epoch, step): (u64, u64) =
                (checkpoint.meta["epoch"].parse().unwrap(), checkpoint.meta["step"].parse().unwrap());
            let reported = *reported.lock().unwrap();
            assert!(
                epoch >= reported,
                "kill {kills}: the process reported epoch {reported}, the checkpoint holds {epoch}"
            );
            assert!(step >= last_step, "kill {kills}: the checkpoint went back from step {last_step} to {step}");
            last_step = step;
        }
    };
    assert!(finished.success(), "the resumed run did not finish cleanly");
    assert_eq!(kills, 20, "the run finished after {kills} kills; it needs more epochs to take 20");
    assert!(inside_writes >= 5, "only {inside_writes} of the 20 kills landed inside a checkpoint write");
    eprintln!("kill -9: {kills} kills, {inside_writes} inside a checkpoint write");
    assert_eq!(losses(&dir.join("run.log.csv")), want, "the killed and resumed run's losses differ");
    // The temporary files the killed writers left are gone: the next successful write sweeps them.
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left beside the checkpoint: {left:?}");
}

/// A checkpoint that does not fit (a file-size limit stands in for a full disk) is a clear error
/// that names the file and says how to go on, and the previous checkpoint is left as it was.
#[test]
fn a_checkpoint_that_does_not_fit_leaves_the_previous_one_intact() {
    let dir = scratch("full-disk");
    let out = dir.join("gamma.safetensors");
    let train = |extra: &[&str], limit_blocks: Option<u32>| {
        let mut args: Vec<String> =
            ["footstepper", "--batch", "8", "--out", out.to_str().unwrap()].map(String::from).to_vec();
        args.extend(extra.iter().map(|s| s.to_string()));
        // The shell ignores SIGXFSZ, so the write fails with EFBIG instead of killing the process.
        let script = match limit_blocks {
            Some(blocks) => format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""),
            None => "exec \"$0\" \"$@\"".into(),
        };
        let mut command = Command::new("sh");
        command.args(["-c", &script, env!("CARGO_BIN_EXE_train")]).args(args);
        if limit_blocks.is_some() {
            // Mesa 25's lavapipe (which `.ci/run` unpacks) backs GPU memory with memfd files, which
            // the file-size limit caps too: its first touch of GPU memory is a SIGBUS. The system's
            // driver (Mesa 22.3 on bookworm) allocates plainly, so only the checkpoint meets the limit.
            command.env_remove("VK_ICD_FILENAMES").env_remove("VK_DRIVER_FILES");
        }
        let run = command.output().unwrap();
        use std::os::unix::process::ExitStatusExt;
        if let Some(signal) = run.status.signal() {
            panic!(
                "the trainer died of signal {signal} under `ulimit -f` (7 is SIGBUS: this machine's Vulkan \
                 driver backs GPU memory with files, which the limit caps; run this test on the system's \
                 Mesa 22.3 lavapipe)"
            );
        }
        run
    };
    let run = train(&["--epochs", "1"], None);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let before = std::fs::read(&out).unwrap();
    assert!(before.len() > 200 * 512, "the checkpoint must exceed the limit below: {} bytes", before.len());
    let run = train(&["--epochs", "2", "--resume", out.to_str().unwrap()], Some(200));
    let stderr = text(&run.stderr);
    assert!(!run.status.success(), "a write past the limit must fail: {stderr}");
    assert!(
        stderr.contains(out.to_str().unwrap())
            && stderr.contains("previous one there is intact")
            && stderr.contains("--resume"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), before, "the previous checkpoint changed");
    manifold_model::Checkpoint::read(&out).unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "a failed write left its temporary file: {leftovers:?}");
}

/// `import-holden` takes the released foot-contact network with both normalisation files, in any
/// order, and names the one missing.
#[test]
fn import_holden_takes_the_footstepper() {
    let test = "cli::import_holden_takes_the_footstepper";
    let Some(network) = shared::shared_file(test, "data/holden-release/network_footstepper.npz") else { return };
    let own = shared::shared_file(test, "data/holden-release/preprocess_footstepper.npz").unwrap();
    let core = shared::shared_file(test, "data/holden-release/preprocess_core.npz").unwrap();
    let out = scratch("import").join("footstepper.safetensors");
    let (network, own, core, path) =
        (network.to_str().unwrap(), own.to_str().unwrap(), core.to_str().unwrap(), out.to_str().unwrap());
    let run = manifold(&["import-holden", network, core, own, "--out", path]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(text(&run.stdout).contains("26949 parameters"), "{}", text(&run.stdout));
    assert_eq!(manifold_model::Checkpoint::read(&out).unwrap().arch, "footstepper");
    let run = manifold(&["import-holden", network, own, "--out", path]);
    assert!(!run.status.success() && text(&run.stderr).contains("preprocess_core.npz"), "{}", text(&run.stderr));
}
