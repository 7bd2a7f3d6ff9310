//! The BVH reader and writer on real files written to disk: every rejection path with a malformed file
//! for each, the error naming file and line, and the writer's output read back.

use std::path::{Path, PathBuf};

use manifold_motion::bvh::{self, Limits};
use manifold_motion::{BvhError, BvhErrorKind, BvhWarningKind};

#[path = "support/shared.rs"]
mod shared;

const VALID: &str = "HIERARCHY
ROOT hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT knee
\t{
\t\tOFFSET 0 -2 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 1 2 0 0 0 0 0 0
0 1 2 90 0 0 0 0 0
";

/// A file in a fresh folder under the system temp dir.
fn file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("manifold-bvh-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn rejected(name: &str, text: &str) -> BvhError {
    let path = file(name, text);
    let error = bvh::read(&path).expect_err("a malformed file must be rejected");
    let message = error.to_string();
    assert!(message.contains(&path.display().to_string()), "{message} does not name the file");
    error
}

fn line_of(error: &BvhError) -> usize {
    error.line.unwrap_or_else(|| panic!("{error} names no line"))
}

#[test]
fn a_valid_file_reads_with_its_skeleton_and_motion() {
    let motion = bvh::read(&file("valid.bvh", VALID)).unwrap();
    assert_eq!(motion.skeleton.len(), 2);
    assert_eq!(motion.frames(), 2);
    assert_eq!(motion.skeleton.joints[1].end_site, Some(glam::Vec3::new(0.0, -1.0, 0.0)));
    // Frame 1 turns the root 90° about Z, so the knee (2 below) swings to +X.
    let knee = motion.pose(1).positions[1];
    assert!((knee - glam::Vec3::new(2.0, 1.0, 2.0)).length() < 1e-5, "{knee}");
}

#[test]
fn a_row_with_the_wrong_value_count_is_rejected_at_its_line() {
    // Short, with a row after it: not a file cut short but a broken one.
    let text = VALID.replace("0 1 2 0 0 0 0 0 0", "0 1 2 0 0 0 0 0");
    let e = rejected("row-length.bvh", &text);
    assert!(matches!(e.kind, BvhErrorKind::RowLength { found: 8, expected: 9 }), "{e}");
    assert_eq!(line_of(&e), 19);
    // Long, the last row or not.
    let e = rejected("row-length-long.bvh", &VALID.replace("0 1 2 90 0 0 0 0 0", "0 1 2 90 0 0 0 0 0 0"));
    assert!(matches!(e.kind, BvhErrorKind::RowLength { found: 10, expected: 9 }), "{e}");
    assert_eq!(line_of(&e), 20);
}

/// The file's motion and what its reading warned of.
fn read_noting(name: &str, text: &str) -> (manifold_motion::Motion, Vec<manifold_motion::BvhWarning>) {
    let path = file(name, text);
    let (motion, warnings) = bvh::read_noting(&path, Limits::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    for w in &warnings {
        assert!(w.to_string().contains(&path.display().to_string()), "{w} does not name the file");
    }
    (motion, warnings)
}

#[test]
fn a_row_count_that_disagrees_with_frames_is_read_as_the_rows_stand_and_warned_of() {
    // Blender's importer reads every row whatever `Frames:` says, so a file it opens opens here.
    let (motion, warnings) = read_noting("row-count.bvh", &VALID.replace("Frames: 2", "Frames: 3"));
    assert_eq!(motion.frames(), 2);
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(warnings[0].kind, BvhWarningKind::RowCount { declared: 3, found: 2 });
    assert_eq!(warnings[0].line, 20);
    let (motion, warnings) = read_noting("row-count-extra.bvh", &format!("{VALID}0 0 0 0 0 0 0 0 0\n"));
    assert_eq!(motion.frames(), 3);
    assert_eq!(warnings[0].kind, BvhWarningKind::RowCount { declared: 2, found: 3 });
    assert_eq!(warnings[0].line, 21);
    assert!(warnings[0].to_string().contains("all 3 are read"), "{}", warnings[0]);
    let (_, warnings) = read_noting("as-declared.bvh", VALID);
    assert!(warnings.is_empty(), "{warnings:?}");
    // No rows at all is no motion.
    let e = rejected("no-rows.bvh", VALID.split("0 1 2 0").next().unwrap());
    assert!(matches!(e.kind, BvhErrorKind::NoRows { expected: 2 }), "{e}");
}

#[test]
fn a_last_row_cut_short_is_left_out_and_warned_of() {
    // A capture whose writing stopped in the middle of a row, blank lines after it.
    let (motion, warnings) = read_noting("cut.bvh", &VALID.replace("0 1 2 90 0 0 0 0 0\n", "0 1 2 90 0 0\n\n\n"));
    assert_eq!(motion.frames(), 1);
    let kinds: Vec<_> = warnings.iter().map(|w| (w.line, w.kind.clone())).collect();
    assert_eq!(
        kinds,
        [
            (20, BvhWarningKind::CutRow { found: 6, expected: 9 }),
            (20, BvhWarningKind::RowCount { declared: 2, found: 1 })
        ]
    );
    assert_eq!(motion.pose(0).positions[1], bvh::read(&file("whole.bvh", VALID)).unwrap().pose(0).positions[1]);
}

#[test]
fn rows_wrapped_over_lines_read_as_rows_and_are_warned_of() {
    // Some writers break long rows (a 100-joint rig's 300 values) over several lines. Each row's
    // lines are short and together exact, so the rows are unambiguous; they are read, and warned of
    // at the first wrapped row's first line (19).
    let wrapped = VALID
        .replace("0 1 2 0 0 0 0 0 0\n", "0 1 2\n0 0 0\n0 0 0\n")
        .replace("0 1 2 90 0 0 0 0 0", "0 1 2 90\n0 0 0 0 0");
    let (motion, warnings) = read_noting("wrapped.bvh", &wrapped);
    let whole = bvh::read(&file("unwrapped.bvh", VALID)).unwrap();
    assert_eq!((motion.rotations.clone(), motion.translations.clone()), (whole.rotations, whole.translations));
    let kinds: Vec<_> = warnings.iter().map(|w| (w.line, w.kind.clone())).collect();
    assert_eq!(kinds, [(19, BvhWarningKind::WrappedRows { rows: 2 })]);
    assert!(warnings[0].to_string().contains("wrapped.bvh:19: 2 motion row(s) are wrapped"), "{}", warnings[0]);
    // A short line that the next one does not complete is no wrap: an error at the short line.
    let e = rejected("wrapped-wrong.bvh", &VALID.replace("0 1 2 0 0 0 0 0 0\n", "0 1 2\n0 0 0 0 0 0 0\n"));
    assert!(matches!(e.kind, BvhErrorKind::RowLength { found: 3, expected: 9 }), "{e}");
    assert_eq!(line_of(&e), 19);
    // A wrapped row cut short at the end is a cut row, left out, at the line it began on.
    let (motion, warnings) = read_noting("wrapped-cut.bvh", &VALID.replace("0 1 2 90 0 0 0 0 0\n", "0 1 2 90\n0 0\n"));
    assert_eq!(motion.frames(), 1);
    assert_eq!(warnings[0].kind, BvhWarningKind::CutRow { found: 6, expected: 9 });
    assert_eq!(warnings[0].line, 20);
}

#[test]
fn keywords_read_in_any_case() {
    // Blender lower-cases every keyword before it compares; a writer that does not capitalise them
    // writes files it opens.
    let mut text = VALID.to_string();
    for (from, to) in [
        ("HIERARCHY", "hierarchy"),
        ("ROOT", "Root"),
        ("OFFSET", "offset"),
        ("CHANNELS", "Channels"),
        ("JOINT", "joint"),
        ("End Site", "end site"),
        ("MOTION", "Motion"),
        ("Frames:", "FRAMES:"),
        ("Frame Time:", "frame time:"),
        ("Xposition", "XPOSITION"),
    ] {
        text = text.replace(from, to);
    }
    let (motion, warnings) = read_noting("lower-case.bvh", &text);
    assert!(warnings.is_empty(), "{warnings:?}");
    let want = bvh::read(&file("upper-case.bvh", VALID)).unwrap();
    assert_eq!(motion.skeleton.joints[1].end_site, want.skeleton.joints[1].end_site);
    assert_eq!((motion.translations, motion.rotations), (want.translations, want.rotations));
}

#[test]
fn non_finite_values_are_rejected() {
    for (name, token) in [("nan", "NaN"), ("inf", "inf"), ("overflow", "1e39")] {
        let e = rejected(&format!("{name}.bvh"), &VALID.replace("0 1 2 90", &format!("0 1 {token} 90")));
        assert!(matches!(e.kind, BvhErrorKind::NotFinite { .. }), "{e}");
        assert_eq!(line_of(&e), 20);
    }
    let e = rejected("offset-nan.bvh", &VALID.replace("OFFSET 0 -2 0", "OFFSET 0 nan 0"));
    assert!(matches!(e.kind, BvhErrorKind::NotFinite { .. }), "{e}");
    assert_eq!(line_of(&e), 8);
    let e = rejected("not-a-number.bvh", &VALID.replace("0 1 2 90", "0 1 two 90"));
    assert!(matches!(e.kind, BvhErrorKind::NotANumber { .. }), "{e}");
}

#[test]
fn zero_frames_are_rejected() {
    let text = VALID.replace("Frames: 2", "Frames: 0").replace("0 1 2 0 0 0 0 0 0\n0 1 2 90 0 0 0 0 0\n", "");
    let e = rejected("zero-frames.bvh", &text);
    assert!(matches!(e.kind, BvhErrorKind::ZeroFrames), "{e}");
    assert_eq!(line_of(&e), 17);
}

#[test]
fn unsupported_channel_layouts_are_rejected() {
    for (name, channels) in [
        ("repeated", "CHANNELS 3 Zrotation Zrotation Yrotation"),
        ("two-rotations", "CHANNELS 2 Zrotation Xrotation"),
        ("two-positions", "CHANNELS 5 Xposition Yposition Zrotation Xrotation Yrotation"),
        ("seven", "CHANNELS 7 Xposition Yposition Zposition Zrotation Xrotation Yrotation Xrotation"),
    ] {
        let e = rejected(&format!("{name}.bvh"), &VALID.replace("CHANNELS 3 Zrotation Xrotation Yrotation", channels));
        assert!(matches!(e.kind, BvhErrorKind::ChannelOrder { .. }), "{name}: {e}");
        assert_eq!(line_of(&e), 9, "{name}");
        assert!(e.to_string().contains("knee"), "{e} does not name the joint");
    }
    let e = rejected(
        "unknown-channel.bvh",
        &VALID.replace("Zrotation Xrotation Yrotation\n\t\tEnd", "Wrotation Xrotation Yrotation\n\t\tEnd"),
    );
    assert!(matches!(e.kind, BvhErrorKind::Syntax { .. }), "{e}");
}

#[test]
fn absurd_sizes_are_rejected_before_reading_the_motion() {
    let e = rejected("huge-frames.bvh", &VALID.replace("Frames: 2", "Frames: 99999999999999"));
    assert!(matches!(e.kind, BvhErrorKind::TooLarge { what: "the frame count", .. }), "{e}");

    let path = file("valid-small-limits.bvh", VALID);
    let tight = |limits: Limits| bvh::read_with(&path, limits).expect_err("past the limit");
    let e = tight(Limits { max_joints: 1, ..Limits::default() });
    assert!(matches!(e.kind, BvhErrorKind::TooLarge { what: "the joint count", .. }), "{e}");
    let e = tight(Limits { max_bytes: 100, ..Limits::default() });
    assert!(matches!(e.kind, BvhErrorKind::TooLarge { what: "the file size in bytes", .. }), "{e}");
    let e = tight(Limits { max_frames: 1, ..Limits::default() });
    assert!(matches!(e.kind, BvhErrorKind::TooLarge { what: "the frame count", .. }), "{e}");
}

#[test]
fn structural_mistakes_are_rejected_with_the_line() {
    let e = rejected("duplicate.bvh", &VALID.replace("JOINT knee", "JOINT hips"));
    assert!(matches!(e.kind, BvhErrorKind::DuplicateJoint(_)), "{e}");
    assert_eq!(line_of(&e), 6);
    let e = rejected("truncated.bvh", &VALID[..VALID.find("MOTION").unwrap() - 3]);
    assert!(matches!(e.kind, BvhErrorKind::UnexpectedEnd { .. }), "{e}");
    let e = rejected("no-header.bvh", &VALID.replace("HIERARCHY", "HIERARCH"));
    assert!(matches!(e.kind, BvhErrorKind::Syntax { .. }), "{e}");
    assert_eq!(line_of(&e), 1);
    let e = rejected("frame-time.bvh", &VALID.replace("Frame Time: 0.0333333", "Frame Time: 0"));
    assert!(matches!(e.kind, BvhErrorKind::FrameTime(_)), "{e}");
    let e = rejected("nested-root.bvh", &VALID.replace("\tJOINT knee", "\tROOT knee"));
    assert!(matches!(&e.kind, BvhErrorKind::NestedRoot(name) if name == "knee"), "{e}");
    assert_eq!(line_of(&e), 6);
    // A misspelt keyword is quoted as written, though keywords are matched in any case.
    let e = rejected("misspelt.bvh", &VALID.replace("OFFSET 0 -2 0", "Ofset 0 -2 0"));
    assert!(matches!(&e.kind, BvhErrorKind::Syntax { found, .. } if found == "Ofset"), "{e}");
    assert_eq!(line_of(&e), 8);
    let e = rejected("after-hierarchy.bvh", &VALID.replace("MOTION", "JOINT stray\nMOTION"));
    assert!(matches!(e.kind, BvhErrorKind::Syntax { expected: "MOTION or ROOT", .. }), "{e}");
}

#[test]
fn a_second_hierarchy_reads_beside_the_first() {
    // A prop after the character, as Blender reads it: its own root, its values after the first's.
    let prop = "ROOT Prop Stick\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition Zposition\n\tEnd Site\n\t{\n\t\tOFFSET 0 5 0\n\t}\n}\nMOTION";
    let text = VALID.replace("MOTION", prop).replace("0 0 0 0 0\n", "0 0 0 0 0 7 8 9\n");
    let motion = bvh::read(&file("prop.bvh", &text)).unwrap();
    let want = bvh::read(&file("without-prop.bvh", VALID)).unwrap();
    assert_eq!(motion.skeleton.len(), 3);
    let stick = motion.skeleton.find("Prop Stick").unwrap();
    assert_eq!((stick, motion.skeleton.joints[stick].parent), (2, None));
    for f in 0..2 {
        let (pose, alone) = (motion.pose(f), want.pose(f));
        assert_eq!(pose.positions[..2], alone.positions[..], "frame {f}: the character is as without the prop");
        assert_eq!(pose.positions[2], glam::Vec3::new(7.0, 8.0, 9.0), "frame {f}: the prop");
    }
    // Written out, both hierarchies come back.
    let path = file("prop-written.bvh", "");
    bvh::write(&motion, &path).unwrap();
    let back = bvh::read(&path).unwrap();
    assert_eq!(back.pose(1).positions, motion.pose(1).positions);
}

#[test]
fn a_missing_file_names_its_path() {
    let path = Path::new("/definitely/not/here.bvh");
    let e = bvh::read(path).expect_err("missing");
    assert!(matches!(e.kind, BvhErrorKind::Io(_)));
    assert!(e.to_string().contains("/definitely/not/here.bvh"), "{e}");
}

/// Cheap, deterministic cousin of the cargo-fuzz target: thousands of mutated files, no panic.
#[test]
fn mutated_files_never_panic() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let alphabet = b" \t\n{}-.0123456789eE:abcdefghijklmnopqrstuvwxyzHIERARCHYROOTJOINTMOTIONFrames";
    for _ in 0..5000 {
        let mut bytes = VALID.as_bytes().to_vec();
        for _ in 0..1 + next() % 4 {
            if bytes.is_empty() {
                break;
            }
            let at = (next() as usize) % bytes.len().max(1);
            match next() % 4 {
                0 => bytes[at] = alphabet[(next() as usize) % alphabet.len()],
                1 => {
                    bytes.remove(at);
                }
                2 => bytes.insert(at, alphabet[(next() as usize) % alphabet.len()]),
                _ => bytes.truncate(at),
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        let _ = bvh::parse(&text, Path::new("mutated.bvh"));
    }
}

#[test]
fn written_files_read_back_to_the_same_joint_positions() {
    let test = "bvh::written_files_read_back_to_the_same_joint_positions";
    // The embedded file needs no shared data, so it runs on a fresh clone too.
    let mut sources = vec![file("valid-written.bvh", VALID)];
    let shared_clips = ["data/cmu-xia-sample/old_13_000.bvh", "data/bandai-namco-2/dataset-2_walk_normal_001.bvh"];
    let part = format!("{test} (the shared clips)");
    sources.extend(shared_clips.iter().map_while(|relative| shared::shared_file(&part, relative)));
    for source in sources {
        let motion = bvh::read(&source).unwrap();
        let out = file("written.bvh", &bvh::to_string(&motion));
        let back = bvh::read(&out).unwrap();
        assert_eq!(back.skeleton.len(), motion.skeleton.len());
        assert_eq!(back.frames(), motion.frames());
        assert_eq!(back.frame_time, motion.frame_time);
        let (a, b) = (motion.global_positions(), back.global_positions());
        let worst = a.iter().zip(&b).map(|(p, q)| (*p - *q).length()).fold(0.0f32, f32::max);
        let size = a.iter().map(|p| p.length()).fold(0.0f32, f32::max);
        assert!(worst <= 1e-5 * size.max(1.0), "{}: positions moved by {worst}", source.display());
    }
}

#[test]
fn joint_names_with_spaces_read_whole_and_write_back() {
    // 3ds Max Biped names its joints with spaces, the brace sometimes on the same line.
    let text = VALID.replace("ROOT hips", "ROOT Bip01 Pelvis").replace("JOINT knee\n\t{", "JOINT Bip01 L  Calf {");
    let motion = bvh::read(&file("spaces.bvh", &text)).unwrap();
    let names: Vec<&str> = motion.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["Bip01 Pelvis", "Bip01 L Calf"]);
    let again = bvh::read(&file("spaces-again.bvh", &bvh::to_string(&motion))).unwrap();
    assert_eq!(again, motion);
}

#[test]
fn a_skeleton_held_out_of_hierarchy_order_writes_as_a_hierarchy() {
    // Joints whose parents precede them but not depth first: hips, spine, leg, head (under spine).
    use glam::{Quat, Vec3};
    use manifold_motion::{Channel, Joint, Motion, Skeleton};
    let rotation = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
    let joint = |name: &str, parent: Option<usize>, y: f32| Joint {
        name: name.into(),
        parent,
        offset: Vec3::new(0.0, y, 0.0),
        channels: rotation.clone(),
        end_site: None,
    };
    let mut hips = joint("hips", None, 0.0);
    hips.channels = [vec![Channel::PositionX, Channel::PositionY, Channel::PositionZ], rotation.clone()].concat();
    let skeleton = Skeleton {
        joints: vec![hips, joint("spine", Some(0), 2.0), joint("leg", Some(0), -3.0), joint("head", Some(1), 1.5)],
    };
    let mut motion = Motion::rest(skeleton, 2, 1.0 / 30.0);
    motion.rotations[5] = Quat::from_rotation_z(0.5);
    motion.rotations[7] = Quat::from_rotation_x(0.25);
    let again = bvh::read(&file("order.bvh", &bvh::to_string(&motion))).unwrap();
    let names: Vec<&str> = again.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["hips", "spine", "head", "leg"], "written depth first");
    let (want, got) = (motion.global_positions(), again.global_positions());
    for (k, name) in ["hips", "spine", "leg", "head"].iter().enumerate() {
        let j = again.skeleton.find(name).unwrap();
        for f in 0..2 {
            let (a, b) = (want[f * 4 + k], got[f * 4 + j]);
            assert!((a - b).length() < 1e-5, "{name} frame {f}: {a} against {b}");
        }
    }
}

#[test]
fn offsets_that_carry_a_rest_rotation_read_their_first_three_values() {
    // NVIDIA's SOMA exports write `OFFSET x y z rx ry rz`, the rest rotation that its first frame
    // also holds; Blender's importer reads the first three, and so do we. Any other count is an
    // error at its line.
    let soma = VALID
        .replace("\tOFFSET 0 0 0\n", "\tOFFSET 0 0 0 0.0 0.0 0.0\n")
        .replace("\t\tOFFSET 0 -2 0\n", "\t\tOFFSET 0 -2 0 90.0 0.19 -12.5\n");
    let motion = bvh::read(&file("soma.bvh", &soma)).unwrap();
    let plain = bvh::read(&file("plain.bvh", VALID)).unwrap();
    assert_eq!(motion, plain, "the rest rotations change nothing that is read");
    for (name, offset) in
        [("four.bvh", "0 -2 0 90.0"), ("five.bvh", "0 -2 0 90.0 1.0"), ("seven.bvh", "0 -2 0 1 2 3 4")]
    {
        let text = VALID.replace("\t\tOFFSET 0 -2 0\n", &format!("\t\tOFFSET {offset}\n"));
        let error = rejected(name, &text);
        assert_eq!(line_of(&error), 8, "{name}: {error}");
    }
    // A hierarchy written on few lines still reads: what follows an OFFSET is only skipped when it
    // is three numbers.
    let compact = VALID.replace(
        "\t\tOFFSET 0 -2 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n",
        "\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tOFFSET 0 -2 0 End Site {\n",
    );
    assert_ne!(compact, VALID);
    assert_eq!(bvh::read(&file("compact.bvh", &compact)).unwrap(), plain);
    let text = VALID.replace("\t\tOFFSET 0 -2 0\n", "\t\tOFFSET 0 -2 0 90.0 nan 1.0\n");
    assert!(matches!(rejected("nan.bvh", &text).kind, BvhErrorKind::NotFinite { .. }));
}

#[test]
fn a_byte_order_mark_and_windows_line_ends_read() {
    let plain = bvh::read(&file("plain.bvh", VALID)).unwrap();
    let windows = format!("\u{feff}{}", VALID.replace('\n', "\r\n"));
    assert_eq!(bvh::read(&file("windows.bvh", &windows)).unwrap(), plain);
}
