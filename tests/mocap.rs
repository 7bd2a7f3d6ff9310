//! The motion pipeline on real captures from `../shared/data`: Bandai-Namco (22 joints, 30 fps, cm)
//! and CMU (31 joints, 120 fps).

use std::path::PathBuf;

use manifold_motion::canonical::{JOINTS, joint};
use manifold_motion::clip::{self, Clip, Target};
use manifold_motion::features::{self, Quirks};
use manifold_motion::layout;
use manifold_motion::retarget::{JointMap, SkeletonChoice};
use manifold_motion::{Error, bvh};

#[path = "support/shared.rs"]
mod shared;

const BANDAI: &str = "data/bandai-namco-2";

fn bandai(test: &str, filter: impl Fn(&str) -> bool) -> Option<Vec<PathBuf>> {
    let dir = shared::shared_dir(test, BANDAI)?;
    let mut files = shared::bvh_files(&dir);
    files.retain(|p| filter(&p.file_name().unwrap().to_string_lossy()));
    assert!(!files.is_empty(), "{test}: no matching BVH files in {}", dir.display());
    Some(files)
}

#[test]
fn bandai_skeletons_are_detected_and_scaled() {
    let Some(files) = bandai("mocap::bandai_skeletons_are_detected_and_scaled", |n| n.ends_with("_001.bvh")) else {
        return;
    };
    for path in files {
        let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
        assert_eq!(clip.binding.map.name, "bandai", "{}", path.display());
        // Thigh + shin ≈ 80 cm against the canonical 14.8 units.
        assert!((clip.binding.scale - 0.1848).abs() < 0.002, "{}: scale {}", path.display(), clip.binding.scale);
        // 30 fps resampled to 60: 2F − 1 frames.
        assert_eq!(clip.canonical.frames(), 2 * clip.source.frames() - 1);
    }
}

#[test]
fn bandai_features_have_a_zero_reference_joint_and_rigid_bones() {
    let Some(files) =
        bandai("mocap::bandai_features_have_a_zero_reference_joint_and_rigid_bones", |n| n.ends_with("1.bvh"))
    else {
        return;
    };
    // Canonical bones that are one rigid source bone in the Bandai skeleton (the shoulders are not).
    let bones = [
        (joint::HIPS, joint::LEFT_UP_LEG),
        (joint::LEFT_UP_LEG, joint::LEFT_LEG),
        (joint::LEFT_LEG, joint::LEFT_FOOT),
        (joint::LEFT_FOOT, joint::LEFT_TOE),
        (joint::RIGHT_LEG, joint::RIGHT_FOOT),
        (joint::HIPS, joint::SPINE),
        (joint::SPINE, joint::SPINE + 1),
        (joint::NECK, joint::NECK + 1),
        (joint::LEFT_ARM, joint::LEFT_FORE_ARM),
        (joint::RIGHT_FORE_ARM, joint::RIGHT_HAND),
        (joint::LEFT_HAND, joint::LEFT_HAND_INDEX),
    ];
    for path in files {
        let f = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap().features(Quirks::Corrected);
        let n = f.frames();
        for t in 0..n {
            assert_eq!(&f.frame(t)[layout::REFERENCE], &[0.0; 3], "{} frame {t}", path.display());
        }
        // Facing +Z, left is +X (the released Xmean has LeftUpLeg x = +1.38, RightUpLeg x = −1.46).
        let x = |j: usize| (0..n).map(|t| f.frame(t)[layout::joint(j).start]).sum::<f32>() / n as f32;
        assert!(x(joint::LEFT_UP_LEG) > 0.5 && x(joint::RIGHT_UP_LEG) < -0.5, "{}: left/right", path.display());
        let world = features::to_world(&f.data, f.placement, false);
        for (a, b) in bones {
            let lengths: Vec<f32> = (0..n).map(|t| (world[t * JOINTS + a] - world[t * JOINTS + b]).length()).collect();
            let mean = lengths.iter().sum::<f32>() / n as f32;
            let spread = lengths.iter().fold(0.0f32, |m, l| m.max((l - mean).abs()));
            assert!(spread < 0.01 * mean, "{}: bone {a}-{b} varies by {spread} around {mean}", path.display());
        }
    }
}

#[test]
fn bandai_walks_have_contact_duty_factors_between_0_4_and_0_8() {
    let Some(files) =
        bandai("mocap::bandai_walks_have_contact_duty_factors_between_0_4_and_0_8", |n| n.contains("_walk_"))
    else {
        return;
    };
    for path in files {
        let f = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap().features(Quirks::Corrected);
        for c in layout::CONTACTS {
            let duty = (0..f.frames()).map(|t| f.frame(t)[c]).sum::<f32>() / f.frames() as f32;
            assert!((0.4..=0.8).contains(&duty), "{}: contact channel {c} duty {duty}", path.display());
        }
    }
}

#[test]
fn bandai_clips_round_trip_onto_their_own_skeleton() {
    let test = "mocap::bandai_clips_round_trip_onto_their_own_skeleton";
    let names = ["walk_normal_001", "run_active_003", "walk-turn-left_elderly_002", "walk-turn-right_feminine_004"];
    let Some(files) = bandai(test, |n| names.iter().any(|m| n.contains(m))) else { return };
    assert_eq!(files.len(), names.len());
    for path in files {
        // At the source rate, so that every input frame has an output frame to compare with.
        let clip = Clip::load(&path, &SkeletonChoice::Auto, 30.0).unwrap();
        let f = clip.features(Quirks::Corrected);
        let motion =
            clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&clip.source, &clip.binding)).unwrap();
        assert_eq!(motion.frames(), clip.source.frames());

        // Joint positions, Bandai units are cm. The last frame is extrapolated (its pose is not in the
        // features), so it is measured apart.
        let (a, b) = (clip.binding.mapped_points(&clip.source), clip.binding.mapped_points(&motion));
        let frames = f.frames();
        let (mut sum, mut max, mut count) = (0.0f64, 0.0f32, 0);
        for (p, q) in a[..frames * JOINTS].iter().zip(&b[..frames * JOINTS]) {
            if let (Some(p), Some(q)) = (p, q) {
                let e = (*p - *q).length();
                sum += f64::from(e);
                max = max.max(e);
                count += 1;
            }
        }
        let mean = sum / f64::from(count);
        eprintln!("{}: round trip mean {mean:.4} cm, max {max:.4} cm", path.file_name().unwrap().to_string_lossy());
        assert!(mean < 0.5, "{}: mean joint error {mean} cm", path.display());
        assert!(max < 2.0, "{}: max joint error {max} cm", path.display());

        // The features of the output match the input's, away from the last 81 frames: the heading is
        // smoothed with a Gaussian of σ = 20 frames cut at 4σ, so the extrapolated last frame reaches
        // the 80 frames before it.
        let back = Clip::from_motion(&path, motion, &SkeletonChoice::Auto, 30.0).unwrap().features(Quirks::Corrected);
        assert_eq!(back.frames(), f.frames());
        for t in 0..frames.saturating_sub(81) {
            for c in 0..layout::CONTACTS.start {
                let d = (f.frame(t)[c] - back.frame(t)[c]).abs();
                assert!(d < 0.02, "{}: frame {t} channel {c} differs by {d}", path.display());
            }
        }
        // The contacts survive too, on every frame: they come from the feet alone, which no filter
        // touches, and the written joints are within 2 cm of the input's (above).
        let differ: Vec<(usize, usize)> = (0..frames)
            .flat_map(|t| layout::CONTACTS.map(move |c| (t, c)))
            .filter(|&(t, c)| f.frame(t)[c] != back.frame(t)[c])
            .collect();
        eprintln!("{}: {} of {} contact labels differ", path.display(), differ.len(), frames * layout::CONTACTS.len());
        assert!(differ.is_empty(), "{}: contact labels differ at (frame, channel) {differ:?}", path.display());
    }
}

#[test]
fn retargeting_onto_the_canonical_skeleton_keeps_the_motion() {
    let Some(files) =
        bandai("mocap::retargeting_onto_the_canonical_skeleton_keeps_the_motion", |n| n.contains("walk_youthful_002"))
    else {
        return;
    };
    let clip = Clip::load(&files[0], &SkeletonChoice::Auto, 60.0).unwrap();
    let f = clip.features(Quirks::Corrected);
    let motion = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::canonical()).unwrap();
    let written = std::env::temp_dir().join(format!("manifold-canonical-{}.bvh", std::process::id()));
    bvh::write(&motion, &written).unwrap();
    let again = Clip::load(&written, &SkeletonChoice::Map(JointMap::cmu()), 60.0).unwrap();
    assert!(
        (again.binding.scale - 1.0).abs() < 1e-5,
        "the canonical skeleton is canonical: scale {}",
        again.binding.scale
    );
    // Different proportions move the joints, but the root motion and contacts must survive.
    let g = again.features(Quirks::Corrected);
    for t in 0..f.frames().saturating_sub(81) {
        for c in layout::ROOT_MOTION {
            let d = (f.frame(t)[c] - g.frame(t)[c]).abs();
            assert!(d < 0.05, "frame {t} channel {c}: {} vs {}", f.frame(t)[c], g.frame(t)[c]);
        }
    }
}

#[test]
fn cmu_clips_read_at_unit_scale_with_the_original_foot_heights() {
    let test = "mocap::cmu_clips_read_at_unit_scale_with_the_original_foot_heights";
    for name in ["neutral_01_000.bvh", "old_13_000.bvh"] {
        let Some(path) = shared::shared_file(test, &format!("data/cmu-xia-sample/{name}")) else { return };
        let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
        assert_eq!(clip.binding.map.name, "cmu");
        assert!((clip.binding.scale - 1.0).abs() < 1e-5, "CMU is the canonical skeleton: {}", clip.binding.scale);
        // 120 fps taken every second frame, as the original's anim[::2].
        assert_eq!(clip.canonical.frames(), clip.source.frames().div_ceil(2));
        let f = clip.features(Quirks::Original);
        let n = f.frames() as f32;
        let mean = |c: usize| (0..f.frames()).map(|t| f.frame(t)[c]).sum::<f32>() / n;
        // Spec errata: heels about 1.8 units and toes about 0.7 on CMU clips, contacts on 55–62 % of normal
        // walks (the old-person style walks with its heels higher).
        let heel = mean(layout::joint(joint::LEFT_FOOT).start + 1);
        let toe = mean(layout::joint(joint::LEFT_TOE).start + 1);
        assert!((1.4..2.5).contains(&heel), "{name}: heel {heel}");
        assert!((0.4..1.1).contains(&toe), "{name}: toe {toe}");
        let contacts = layout::CONTACTS.map(mean).sum::<f32>() / 4.0;
        if name.starts_with("neutral") {
            assert!((0.5..0.65).contains(&contacts), "{name}: contacts {contacts}");
        }
    }
}

/// `motion` with its leaf toe joint `name` taken away and its foot given an End Site `beyond` file
/// units farther forward than the toe joint was, level in the foot's rest frame: a rig with no toe
/// joint, whose toe is the tip of a foot that does not bend.
fn with_a_tip_for_a_toe(mut motion: manifold_motion::Motion, name: &str, beyond: f32) -> manifold_motion::Motion {
    let j = motion.skeleton.find(name).unwrap();
    assert!(motion.skeleton.children(j).next().is_none(), "{name} is a leaf");
    let joints = motion.skeleton.len();
    let toe = motion.skeleton.joints[j].offset;
    let forward = glam::Vec3::new(toe.x, 0.0, toe.z).normalize();
    let foot = motion.skeleton.joints[j].parent.unwrap();
    motion.skeleton.joints[foot].end_site = Some(toe + forward * beyond);
    motion.skeleton.joints.remove(j);
    for joint in &mut motion.skeleton.joints {
        joint.parent = joint.parent.map(|p| if p > j { p - 1 } else { p });
    }
    let keep = |i: usize| i % joints != j;
    motion.translations = (0..motion.translations.len()).filter(|&i| keep(i)).map(|i| motion.translations[i]).collect();
    motion.rotations = (0..motion.rotations.len()).filter(|&i| keep(i)).map(|i| motion.rotations[i]).collect();
    motion
}

/// A foot with no toe joint turns about the ball of the foot as the heel lifts, so its tip, the toe
/// such a rig has, goes through the floor: the floor stays under the standing feet rather than at
/// the lowest tip. The Xia clips on the CMU rig, their toe joints taken away and a tip put 1.5
/// units beyond where each was, keep the floor the clips have with their toes within 0.4 units
/// (0.18 and 0.30: a standing tip stands a little lower than a ball), where at the lowest tip it is
/// 0.9 lower. cmu-daz's DAZ skeleton has no toe joints, and its walks (subject 08) rise along the
/// walk, as on tilted ground: they keep contacts on 32–52 % of their frames on each heel and toe,
/// as the studio's walks do on 40–80 % (from the lowest point, 0 % on one walk and 16–21 % on
/// another).
#[test]
fn a_foot_without_a_toe_joint_stands_on_the_floor_its_tip_goes_through() {
    let test = "mocap::a_foot_without_a_toe_joint_stands_on_the_floor_its_tip_goes_through";
    for name in ["neutral_01_000.bvh", "old_13_000.bvh"] {
        let Some(path) = shared::shared_file(test, &format!("data/cmu-xia-sample/{name}")) else { return };
        let with_toes = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
        let tips = ["LeftToeBase", "RightToeBase"]
            .iter()
            .fold(bvh::read(&path).unwrap(), |m, toe| with_a_tip_for_a_toe(m, toe, 1.5));
        let tips = Clip::from_motion(&path, tips, &SkeletonChoice::Auto, 60.0).unwrap();
        assert!(
            tips.canonical.toe_tips && !with_toes.canonical.toe_tips,
            "{name}: the toes are tips on the rig without toe joints alone"
        );
        let (floor, tips_floor) =
            (with_toes.features(Quirks::Corrected).placement.floor, tips.features(Quirks::Corrected).placement.floor);
        let lowest_tip = tips
            .canonical
            .positions
            .chunks(JOINTS)
            .flat_map(|frame| [frame[joint::LEFT_TOE].y, frame[joint::RIGHT_TOE].y])
            .fold(f32::INFINITY, f32::min);
        eprintln!(
            "{name}: floor {floor:.3} with the toe joints, {tips_floor:.3} on the tips, the lowest tip {lowest_tip:.3}"
        );
        assert!(floor - lowest_tip > 0.5, "{name}: the tips go {} through the floor", floor - lowest_tip);
        assert!((tips_floor - floor).abs() < 0.4, "{name}: the floor {tips_floor} on the tips against {floor}");
    }
    let Some(daz) = shared::shared_dir(test, "data/cmu-daz") else { return };
    for n in 1..=11 {
        let path = daz.join(format!("08_{n:02}.bvh"));
        let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
        assert!(clip.canonical.toe_tips, "{}: no toe joints", path.display());
        let f = clip.features(Quirks::Corrected);
        for c in layout::CONTACTS {
            let duty = (0..f.frames()).map(|t| f.frame(t)[c]).sum::<f32>() / f.frames() as f32;
            assert!((0.3..=0.8).contains(&duty), "{}: contact channel {c} duty {duty}", path.display());
        }
    }
}

#[test]
fn unknown_skeletons_and_incomplete_maps_say_what_is_missing() {
    let Some(files) =
        bandai("mocap::unknown_skeletons_and_incomplete_maps_say_what_is_missing", |n| n.contains("walk_normal_001"))
    else {
        return;
    };
    let e = Clip::load(&files[0], &SkeletonChoice::Map(JointMap::cmu()), 60.0).unwrap_err();
    let message = e.to_string();
    assert!(matches!(e, Error::UnmappedJoints { .. }), "{message}");
    assert!(message.contains("LeftUpLeg") && message.contains("RightHandIndex1"), "{message}");

    let dir = std::env::temp_dir().join(format!("manifold-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let map = dir.join("partial.toml");
    std::fs::write(&map, "unit_cm = 1.0\n[joints]\nHips = \"Hips\"\nLeftUpLeg = \"UpperLeg_L\"\n").unwrap();
    let e = SkeletonChoice::parse(map.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("partial.toml") && e.contains("RightFoot") && !e.contains("LeftHandIndex1"), "{e}");

    // The Bandai map written as TOML reads back and binds like the built-in one.
    let full = dir.join("bandai.toml");
    std::fs::write(&full, JointMap::bandai().to_toml()).unwrap();
    let choice = SkeletonChoice::parse(full.to_str().unwrap()).unwrap();
    let clip = Clip::load(&files[0], &choice, 60.0).unwrap();
    assert!((clip.binding.scale - 0.1848).abs() < 0.002);
}

/// Every clip in one body: each bone at the canonical length along its own direction, with
/// `canonical-pelvis` the pelvis in the canonical shape too, with `canonical-pelvis-feet` the feet as
/// well, and with `canonical-pelvis-feet-shoulders` the shoulders. The feet must keep their contacts,
/// stay on the floor and not start sliding, on Bandai-Namco and on the other lab's CMU clips
/// (DAZ-named, mapped automatically, and the Xia clips on the CMU rig). The pelvis's shape, the
/// feet's and where the shoulders hang are each rig's own until they are made one.
#[test]
fn canonical_proportions_keep_contacts_floor_and_planted_feet() {
    use manifold_motion::canonical::{self, JOINTS as J, joint};
    use manifold_motion::metrics;
    use manifold_motion::retarget::{self, Proportions};
    let test = "mocap::canonical_proportions_keep_contacts_floor_and_planted_feet";
    let Some(bandai) = bandai(test, |n| n.contains("_001.bvh") || n.contains("_014.bvh")) else { return };
    let daz = shared::shared_dir(test, "data/cmu-daz").unwrap();
    let xia = shared::shared_dir(test, "data/cmu-xia-sample").unwrap();
    let mut files = bandai;
    let bandai_files = files.len();
    files.extend(["08_01", "09_01", "13_10", "16_01"].map(|n| daz.join(format!("{n}.bvh"))));
    files.extend(["neutral_01_000", "old_13_000"].map(|n| xia.join(format!("{n}.bvh"))));
    let clips: Vec<Clip> = files.iter().map(|path| Clip::load(path, &SkeletonChoice::Auto, 60.0).unwrap()).collect();
    let shoulders = Proportions::CanonicalPelvisFeetShoulders;
    for proportions in
        [Proportions::Canonical, Proportions::CanonicalPelvis, Proportions::CanonicalPelvisFeet, shoulders]
    {
        let (mut agree, mut labels, mut skate_source, mut skate_body, mut n) = (0usize, 0usize, 0.0f64, 0.0f64, 0.0);
        // Each clip's left hip joint from its hips joint, root-local and in cm, averaged over its frames.
        let mut hip_joint = Vec::new();
        // Each clip's flat feet's pitch in degrees, and its toes' turn.
        let mut pitch = Vec::new();
        // How far under the line across each clip hangs its shoulders from Neck1, in degrees.
        let mut hanging = Vec::new();
        for (clip, path) in clips.iter().zip(&files) {
            let (a, b) = (clip.features(Quirks::Corrected), clip.features_in(Quirks::Corrected, proportions));
            assert_eq!(a.frames(), b.frames());
            let body = clip.canonical.in_proportions(proportions);
            pitch.push((body.flat_foot_pitch().map(f32::to_degrees), body.toe_turn.to_degrees()));
            hanging.push(body.hanging_shoulders().map(|d| (-d.y).asin().to_degrees()));
            if proportions.canonical_feet() {
                // The way back to world space turns the toes and the shoulders back: the pose is the
                // pelvis's alone.
                let pelvis = clip.features_in(Quirks::Corrected, Proportions::CanonicalPelvis);
                let (back, want) = (
                    features::to_world(&b.data, b.placement, false),
                    features::to_world(&pelvis.data, pelvis.placement, false),
                );
                // The reference joint is on the floor, which has moved under the turned toes.
                let body_joints = |w: &[glam::Vec3]| w.chunks(J).flat_map(|f| f[1..].to_vec()).collect::<Vec<_>>();
                let (back, want) = (body_joints(&back), body_joints(&want));
                let worst = back.iter().zip(&want).map(|(x, y)| (*x - *y).length()).fold(0.0f32, f32::max);
                assert!(
                    worst < 1e-3,
                    "{}: the feet's turn not undone on the way back, {worst} units off",
                    path.display()
                );
            }
            for j in 2..J {
                let p = canonical::PARENTS[j].unwrap();
                let worst = (0..body.frames())
                    .map(|t| ((body.frame(t)[j] - body.frame(t)[p]).length() - canonical::bone_length(j)).abs())
                    .fold(0.0f32, f32::max);
                // The canonical pelvis made symmetric: its hip bones differ from the skeleton's by 0.02.
                // The shoulders turned as mirror images about Neck1, which the canonical skeleton
                // has off their middle by 0.17: their bones change by a few thousandths.
                let within =
                    if matches!(j, joint::LEFT_UP_LEG | joint::RIGHT_UP_LEG | joint::LEFT_ARM | joint::RIGHT_ARM) {
                        0.03
                    } else {
                        1e-4
                    };
                assert!(
                    worst < within,
                    "{} {proportions:?}: bone {j} off its canonical length by {worst}",
                    path.display()
                );
            }
            // On a rig with no toe joint the floor may stand under the standing feet rather than at
            // the lowest heel or toe (`features::floor_height`); on every other rig it is that point.
            let lowest = (0..body.frames())
                .flat_map(|t| layout::CONTACT_JOINTS.map(|j| body.frame(t)[j].y))
                .fold(f32::INFINITY, f32::min);
            let moved_floor = b.placement.floor != lowest;
            assert!(
                !moved_floor || clip.canonical.toe_tips,
                "{}: the floor moved on a rig with toe joints",
                path.display()
            );
            for t in 0..a.frames() {
                for c in layout::CONTACTS {
                    agree += usize::from(a.frame(t)[c] == b.frame(t)[c]);
                    labels += 1;
                }
                if !moved_floor {
                    let floor = layout::CONTACT_JOINTS
                        .iter()
                        .map(|&j| b.frame(t)[layout::joint(j).start + 1])
                        .fold(f32::MAX, f32::min);
                    assert!(floor > -0.05, "{} frame {t}: a foot below the floor at {floor}", path.display());
                }
            }
            if moved_floor {
                // A rig with no toe joint has its toes at the feet's tips, which go lower than a
                // ball as the heels lift, and cmu-daz's walks rise along the walk
                // (`a_foot_without_a_toe_joint_stands_on_the_floor_its_tip_goes_through`): where the
                // floor is not the lowest point, the feet that stand (heel and toe still) stand on
                // it, the middle of them at most half a unit over it. Ten or more stand.
                let at = |t: usize, j: usize| body.frame(t)[j];
                let still = |t: usize, j: usize| (at(t, j) - at(t - 1, j)).length_squared() < layout::CONTACT_SPEED2;
                let mut standing: Vec<f32> = (1..body.frames())
                    .flat_map(|t| {
                        [(joint::LEFT_FOOT, joint::LEFT_TOE), (joint::RIGHT_FOOT, joint::RIGHT_TOE)].map(|f| (t, f))
                    })
                    .filter(|&(t, (heel, toe))| still(t, heel) && still(t, toe))
                    .map(|(t, (_, toe))| at(t, toe).y - b.placement.floor)
                    .collect();
                standing.sort_by(f32::total_cmp);
                assert!(standing.len() >= retarget::MIN_FLAT_FEET, "{}: {} feet stand", path.display(), standing.len());
                let middle = standing[standing.len() / 2];
                assert!(
                    (0.0..=0.5).contains(&middle),
                    "{} {proportions:?}: standing toes {middle} over the floor",
                    path.display()
                );
            }
            let cm = clip.binding.cm_per_unit();
            skate_source += metrics::foot_skate(&a.data, &a.data) * cm;
            skate_body += metrics::foot_skate(&b.data, &b.data) * cm;
            n += 1.0;
            let at = |t: usize, j: usize| glam::Vec3::from_slice(&b.frame(t)[layout::joint(j)]);
            let sum: glam::Vec3 = (0..b.frames()).map(|t| at(t, joint::LEFT_UP_LEG) - at(t, joint::HIPS)).sum();
            hip_joint.push(sum / b.frames() as f32 * cm as f32);
        }
        let share = agree as f64 / labels as f64;
        eprintln!(
            "{proportions:?}, {} clips: contact labels agree on {:.1} %; skating {:.3} cm per contact frame as captured, {:.3} in one body",
            files.len(),
            100.0 * share,
            skate_source / n,
            skate_body / n
        );
        assert!(share > 0.95, "{proportions:?}: contact labels agree on {share}");
        let (skate_source, skate_body) = (skate_source / n, skate_body / n);
        assert!(skate_body < 1.5 * skate_source + 0.02, "{proportions:?}: skating {skate_body} against {skate_source}");
        // The Bandai rig's hip joints against the CMU rig's (the Xia clips): 7.6 cm higher and 6 cm
        // wider in one body by lengths alone (9.7 cm apart), 2.2 cm apart with the canonical pelvis:
        // what is left is how each rig's spine joint tilts the pelvis's frame, and the performers'.
        let mean = |v: &[glam::Vec3]| v.iter().copied().sum::<glam::Vec3>() / v.len() as f32;
        let gap = (mean(&hip_joint[..bandai_files]) - mean(&hip_joint[files.len() - 2..])).length();
        eprintln!(
            "{proportions:?}: the left hip joint from the hips, Bandai-Namco's against the CMU rig's: {gap:.2} cm apart"
        );
        // A flat foot's pitch, ankle to toe: each rig's and capture's own (Bandai-Namco's 39°, the
        // CMU rig's 14°), and with the feet in the canonical shape, the canonical rest pose's plus the
        // lift of a planted foot (14.7°) on all three.
        let sets = [
            ("Bandai-Namco", 0..bandai_files),
            ("cmu-daz", bandai_files..files.len() - 2),
            ("Xia", files.len() - 2..files.len()),
        ];
        let standing = (canonical::foot_pitch() + retarget::FLAT_FOOT_LIFT).to_degrees();
        let mut means = Vec::new();
        for (name, range) in sets {
            let p: Vec<f32> = pitch[range.clone()].iter().filter_map(|p| p.0).collect();
            let (lo, hi) = p.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            let turn: Vec<f32> = pitch[range.clone()].iter().map(|p| p.1).collect();
            let mean = p.iter().sum::<f32>() / p.len() as f32;
            eprintln!(
                "{proportions:?} {name}: flat feet pitched {mean:.1}° ({lo:.1} to {hi:.1}) over {} of {} clips; toes turned {:.1}°",
                p.len(),
                turn.len(),
                turn.iter().sum::<f32>() / turn.len() as f32
            );
            means.push(mean);
        }
        if proportions.canonical_feet() {
            for m in &means {
                assert!((m - standing).abs() < 1.5, "{proportions:?}: flat feet pitched {means:?}°, not {standing}°");
            }
        } else {
            assert!(means[0] - means[2] > 20.0, "{proportions:?}: flat feet pitched {means:?}°");
        }
        match proportions {
            Proportions::Canonical => assert!(gap > 5.0, "{proportions:?}: hip joints {gap} cm apart"),
            _ => assert!(gap < 3.0, "{proportions:?}: hip joints {gap} cm apart"),
        }
        // Where the shoulders hang: Bandai-Namco's rig about 20° under the line across, CMU subject
        // 16's ASF rig (the clip 16_01) 11°, the Xia clips' old man 5°. In the shoulders' canonical
        // shape, every clip whose arms hang at all hangs them as the canonical body does.
        let canonical_deg = (-retarget::canonical_shoulders().y).asin().to_degrees();
        let subject_16 = hanging[files.len() - 3].expect("16_01's arms hang");
        let old = hanging[files.len() - 1].expect("the old man's arms hang");
        let bandai_deg: Vec<f32> = hanging[..bandai_files].iter().flatten().copied().collect();
        let bandai_mean = bandai_deg.iter().sum::<f32>() / bandai_deg.len() as f32;
        eprintln!(
            "{proportions:?}: shoulders hang {bandai_mean:.1}° on Bandai-Namco ({} of {bandai_files} clips), \
             {subject_16:.1}° on 16_01, {old:.1}° on the old man; the canonical body {canonical_deg:.1}°",
            bandai_deg.len()
        );
        if proportions == shoulders {
            for (h, path) in hanging.iter().zip(&files) {
                if let Some(h) = h {
                    assert!(
                        (h - canonical_deg).abs() < 0.1,
                        "{}: shoulders hang at {h}°, not {canonical_deg}°",
                        path.display()
                    );
                }
            }
        } else {
            assert!(
                bandai_mean - subject_16 > 5.0 && bandai_mean - old > 10.0,
                "{proportions:?}: shoulders hang {hanging:?}"
            );
        }
    }
}

/// A result in the canonical body written onto another rig stands on that rig's feet: with
/// `canonical-pelvis-feet`, a Bandai-Namco walk put onto the Xia clips' CMU rig, read back there,
/// has the flat feet of the CMU rig's own captures, not Bandai-Namco's.
#[test]
fn feet_in_the_canonical_shape_go_onto_another_rig_as_its_own() {
    use manifold_motion::retarget::Proportions;
    let test = "mocap::feet_in_the_canonical_shape_go_onto_another_rig_as_its_own";
    let Some(walk) = bandai(test, |n| n == "dataset-2_walk_normal_001.bvh") else { return };
    let xia = shared::shared_dir(test, "data/cmu-xia-sample").unwrap().join("neutral_01_000.bvh");
    let feet = Proportions::CanonicalPelvisFeet;
    let input = Clip::load(&walk[0], &SkeletonChoice::Auto, 60.0).unwrap();
    let rig = Clip::load(&xia, &SkeletonChoice::Auto, 60.0).unwrap();
    let degrees = |motion: &manifold_motion::Motion| {
        let back = Clip::from_motion(&xia, motion.clone(), &SkeletonChoice::Auto, 60.0).unwrap();
        back.canonical.flat_foot_pitch().expect("a walk has flat feet").to_degrees()
    };
    let own = rig.canonical.flat_foot_pitch().unwrap().to_degrees();
    let target = Target::of(&rig.source, &rig.binding);
    let features = input.features_in(Quirks::Corrected, feet);
    let turn = clip::rig_turns(&rig.source, &rig.binding, feet).toe;
    let onto = |toe_turn: f32| {
        let placement = features::Placement { toe_turn, ..features.placement };
        clip::to_motion(&features.data, features.frame_time, placement, &target).unwrap()
    };
    let (theirs, inputs) = (degrees(&onto(turn)), degrees(&onto(features.placement.toe_turn)));
    let bandai = input.canonical.flat_foot_pitch().unwrap().to_degrees();
    eprintln!(
        "flat feet: the CMU rig's captures {own:.1}°, Bandai-Namco's {bandai:.1}°; the walk on the CMU rig {theirs:.1}° \
         (turned by the rig's {:.1}°), {inputs:.1}° by the input's turn",
        turn.to_degrees()
    );
    assert!((theirs - own).abs() < 3.0, "the walk's flat feet on the CMU rig at {theirs}°, its captures' at {own}°");
    // The input's turn would give the CMU rig Bandai-Namco's feet.
    assert!((inputs - own).abs() > 10.0, "by the input's turn {inputs}°, by the rig's {theirs}°");
}

/// With `canonical-pelvis-feet-shoulders` the shoulders go back as the rig written onto hangs them:
/// a Bandai-Namco walk put onto the Xia clips' old man, whose shoulders hang 5° under the line
/// across, read back there, hangs them as he does, not 20° as Bandai-Namco's walker does.
#[test]
fn shoulders_in_the_canonical_shape_go_onto_another_rig_as_its_own() {
    use manifold_motion::retarget::Proportions;
    let test = "mocap::shoulders_in_the_canonical_shape_go_onto_another_rig_as_its_own";
    let Some(walk) = bandai(test, |n| n == "dataset-2_walk_normal_001.bvh") else { return };
    let old = shared::shared_dir(test, "data/cmu-xia-sample").unwrap().join("old_13_000.bvh");
    let body = Proportions::CanonicalPelvisFeetShoulders;
    let input = Clip::load(&walk[0], &SkeletonChoice::Auto, 60.0).unwrap();
    let rig = Clip::load(&old, &SkeletonChoice::Auto, 60.0).unwrap();
    let degrees = |clip: &Clip| {
        let d = clip.canonical.hanging_shoulders().expect("the arms hang");
        (-d.y).asin().to_degrees()
    };
    let back = |motion: manifold_motion::Motion| Clip::from_motion(&old, motion, &SkeletonChoice::Auto, 60.0).unwrap();
    let target = Target::of(&rig.source, &rig.binding);
    let features = input.features_in(Quirks::Corrected, body);
    let onto = |turns: clip::Turns| {
        clip::to_motion(&features.data, features.frame_time, turns.place(features.placement), &target).unwrap()
    };
    let (own, walker) = (degrees(&rig), degrees(&input));
    let theirs = degrees(&back(onto(clip::rig_turns(&rig.source, &rig.binding, body))));
    let inputs = degrees(&back(onto(clip::Turns { toe: 0.0, shoulder: features.placement.shoulder_turn })));
    eprintln!(
        "shoulders under the line across: the old man's {own:.1}°, the walker's {walker:.1}°; the walk on the old man's \
         rig {theirs:.1}° by his turn, {inputs:.1}° by the walker's"
    );
    assert!((theirs - own).abs() < 2.0, "the walk's shoulders on the old man's rig at {theirs}°, his at {own}°");
    // The walker's turn would hang the old man's shoulders as the walker's hang.
    assert!((inputs - own).abs() > 10.0, "by the walker's turn {inputs}°, by the old man's {theirs}°");
}

/// `hold_out` leaves every file whose name contains it out of training (a style left out), beside the
/// hashed split; the other files keep their hashed split.
#[test]
fn a_held_out_style_goes_to_validation_whole() {
    use manifold_motion::dataset::{self, PrepareOptions};
    let test = "mocap::a_held_out_style_goes_to_validation_whole";
    let Some(files) = bandai(test, |n| n.starts_with("dataset-2_walk_") && n.contains("_01")) else {
        return;
    };
    let files: Vec<PathBuf> = files.into_iter().take(40).collect();
    let hashed = dataset::prepare(&files, &PrepareOptions::default(), |_| {});
    let options = PrepareOptions { hold_out: vec!["_elderly_".into()], ..PrepareOptions::default() };
    let held = dataset::prepare(&files, &options, |_| {});
    let mut elderly = 0;
    for (a, b) in hashed.files.iter().zip(&held.files) {
        if a.path.contains("_elderly_") {
            assert!(b.validation, "{} trained", b.path);
            elderly += 1;
        } else {
            assert_eq!(a.validation, b.validation, "{} changed side", b.path);
        }
    }
    assert!(elderly >= 3 && elderly < files.len(), "{elderly} elderly files of {}", files.len());
    for n in 0..held.len() {
        let file = &held.files[held.window_file[n] as usize];
        assert_eq!(held.window_split[n], u8::from(file.validation), "window {n} of {}", file.path);
    }
}

/// What the rule for hanging arms (`retarget::Hanging`) changes: for other angles from the chest's
/// down and other numbers of frames, on every clip of Bandai-Namco, cmu-daz and the Xia clips, how
/// many clips hang their arms at all, how many change side, and how far the shoulders (and with
/// them the arms) move in the shoulders' canonical shape against the features' own rule: the mean
/// over frames of the six arm joints' distance, in cm. The record's figures for "Which frames count
/// as hanging".
#[test]
#[ignore]
fn measure_hanging_rules() {
    use manifold_motion::retarget::{Hanging, Proportions};
    let test = "mocap::measure_hanging_rules";
    let arms = [
        joint::LEFT_ARM,
        joint::LEFT_ARM + 1,
        joint::LEFT_ARM + 2,
        joint::RIGHT_ARM,
        joint::RIGHT_ARM + 1,
        joint::RIGHT_ARM + 2,
    ];
    let rules: Vec<Hanging> = [30.0f32, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0]
        .into_iter()
        .flat_map(|deg| [15, 30, 60].map(|frames| Hanging { angle: deg.to_radians(), frames }))
        .collect();
    for (name, relative) in [("Bandai-Namco", BANDAI), ("cmu-daz", "data/cmu-daz"), ("Xia", "data/cmu-xia-sample")] {
        let Some(dir) = shared::shared_dir(test, relative) else { return };
        let files = shared::bvh_files(&dir);
        // Per rule: clips hanging, clips changing side, the sum over clips of the arms' mean
        // distance from the rule's in cm, and the worst clip's.
        let mut rows = vec![(0usize, 0usize, 0.0f64, (0.0f64, String::new())); rules.len()];
        for path in &files {
            let clip = Clip::load(path, &SkeletonChoice::Auto, 60.0).unwrap();
            let body = clip.canonical.in_proportions(Proportions::CanonicalPelvisFeet);
            let cm = clip.binding.cm_per_unit();
            let own = body.with_canonical_shoulders();
            let hangs = body.hanging_shoulders().is_some();
            for (rule, row) in rules.iter().zip(&mut rows) {
                let other = body.with_canonical_shoulders_by(*rule);
                let moved = (0..body.frames())
                    .flat_map(|t| arms.map(|j| f64::from((other.frame(t)[j] - own.frame(t)[j]).length())))
                    .sum::<f64>()
                    / (body.frames() * arms.len()) as f64
                    * cm;
                let hangs_by_rule = body.hanging_shoulders_by(*rule).is_some();
                row.0 += usize::from(hangs_by_rule);
                row.1 += usize::from(hangs_by_rule != hangs);
                row.2 += moved;
                if moved > row.3.0 {
                    row.3 = (moved, path.file_stem().unwrap().to_string_lossy().into_owned());
                }
            }
        }
        eprintln!(
            "\n{name}, {} clips: rule | clips hanging | changing side | arms moved, mean | worst clip",
            files.len()
        );
        for (rule, (hanging, changed, sum, (worst, clip))) in rules.iter().zip(&rows) {
            eprintln!(
                "| {:.0}°, {} frames | {hanging} | {changed} | {:.3} cm | {worst:.2} cm ({clip}) |",
                rule.angle.to_degrees(),
                rule.frames,
                sum / files.len() as f64
            );
        }
    }
}

/// The rule for hanging arms is a parameter (`retarget::Hanging`), measured by
/// `measure_hanging_rules`: near the features' own rule a walk's shoulders are found where they
/// were, on each lab's rig; a rule no frame meets, by its count or its angle, finds none, and
/// leaves the shoulders as they are.
#[test]
fn a_walk_hangs_its_shoulders_alike_under_neighbouring_rules() {
    use manifold_motion::retarget::{Hanging, Proportions};
    let test = "mocap::a_walk_hangs_its_shoulders_alike_under_neighbouring_rules";
    let Some(bandai) = bandai(test, |n| n == "dataset-2_walk_normal_001.bvh") else { return };
    let daz = shared::shared_file(test, "data/cmu-daz/08_01.bvh").unwrap();
    let xia = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh").unwrap();
    for path in [&bandai[0], &daz, &xia] {
        let clip = Clip::load(path, &SkeletonChoice::Auto, 60.0).unwrap();
        let body = clip.canonical.in_proportions(Proportions::CanonicalPelvisFeet);
        let own = body.hanging_shoulders().expect("a walk's arms hang");
        assert_eq!(body.hanging_shoulders_by(Hanging::RULE), Some(own));
        for degrees in [40.0f32, 50.0] {
            let rule = Hanging { angle: degrees.to_radians(), ..Hanging::RULE };
            let other = body.hanging_shoulders_by(rule).expect("a walk's arms hang");
            let apart = own.angle_between(other).to_degrees();
            assert!(apart < 0.1, "{}: shoulders {apart}° apart under {degrees}° and the rule's 45°", path.display());
        }
        // Too many frames, or no angle at all (no arm points exactly down): nothing hangs.
        for never in [Hanging { frames: body.frames() + 1, ..Hanging::RULE }, Hanging { angle: 0.0, ..Hanging::RULE }] {
            assert_eq!(body.hanging_shoulders_by(never), None, "{}: {never:?}", path.display());
            assert_eq!(body.with_canonical_shoulders_by(never), body);
        }
        assert_ne!(body.with_canonical_shoulders(), body, "{}: the shoulders did not turn", path.display());
    }
}
