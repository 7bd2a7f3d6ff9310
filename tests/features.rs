//! The 73-channel features on synthetic walks whose answers are known, and their way back.

use manifold_motion::canonical::{self, JOINTS, joint};
use manifold_motion::dataset::Dataset;
use manifold_motion::features::{self, Quirks};
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::synth::{self, Gait};
use manifold_motion::window::{self, Normalisation, Windowing};

/// Frames far enough from both ends that the σ = 20 heading filter does not see the edges.
fn interior(frames: usize) -> std::ops::Range<usize> {
    90..frames - 90
}

#[test]
fn a_synthetic_walk_keeps_every_bone_length() {
    let walk = synth::walk(Gait::walk(11.0, 0.3));
    for f in 0..walk.motion.frames() {
        let p = walk.motion.frame(f);
        for j in 2..JOINTS {
            let parent = canonical::PARENTS[j].unwrap();
            if parent == joint::HIPS && j != joint::LEFT_UP_LEG && j != joint::RIGHT_UP_LEG && j != joint::SPINE {
                continue;
            }
            let length = (p[j] - p[parent]).length();
            let rest = canonical::bone_length(j);
            assert!(
                (length - rest).abs() < 1e-3 * rest.max(1.0),
                "frame {f} {}: {length} vs {rest}",
                canonical::NAMES[j]
            );
        }
    }
}

#[test]
fn straight_walk_features_show_the_known_speed_and_no_turning() {
    let gait = Gait::walk(10.0, 0.0);
    let walk = synth::walk(gait);
    let f = features::extract(&walk.motion, Quirks::Corrected);
    let per_frame = gait.speed / gait.fps as f32;
    for t in interior(f.frames()) {
        let frame = f.frame(t);
        let v = &frame[layout::ROOT_VELOCITY];
        assert!((v[1] - per_frame).abs() < 0.02 * per_frame, "frame {t}: forward {} vs {per_frame}", v[1]);
        assert!(v[0].abs() < 0.02 * per_frame, "frame {t}: sideways {}", v[0]);
        assert!(frame[layout::ROOT_YAW].abs() < 1e-4, "frame {t}: yaw {}", frame[layout::ROOT_YAW]);
        assert_eq!(&frame[layout::REFERENCE], &[0.0, 0.0, 0.0]);
    }
}

#[test]
fn turning_walk_features_show_the_known_yaw_velocity() {
    for turn in [0.5f32, -0.25] {
        let gait = Gait::walk(8.0, turn);
        let f = features::extract(&synth::walk(gait).motion, Quirks::Corrected);
        // ω is minus the change in heading per frame (spec errata).
        let expect = -turn / gait.fps as f32;
        for t in interior(f.frames()) {
            let yaw = f.frame(t)[layout::ROOT_YAW];
            assert!((yaw - expect).abs() < 0.01 * expect.abs(), "turn {turn} frame {t}: {yaw} vs {expect}");
        }
    }
}

#[test]
fn contacts_match_the_planted_feet() {
    let walk = synth::walk(Gait::walk(11.0, 0.25));
    let f = features::extract(&walk.motion, Quirks::Corrected);
    let frames = f.frames();
    let near_transition = |t: usize, k: usize| {
        let lo = t.saturating_sub(4);
        let hi = (t + 5).min(frames);
        (lo..hi).any(|u| walk.contacts[u][k] != walk.contacts[u + 1][k])
    };
    let mut disagree = 0;
    for t in 0..frames {
        let c = &f.frame(t)[layout::CONTACTS];
        for (k, &label) in c.iter().enumerate() {
            let known = walk.contacts[t][k] && walk.contacts[t + 1][k];
            if (label == 1.0) != known {
                // The original's rule (slow and low) also fires as a foot eases off or onto the ground.
                assert!(near_transition(t, k), "frame {t} contact {k}: feature {label} but planted {known}");
                disagree += 1;
            }
        }
    }
    assert!(disagree * 10 < frames * 4, "{disagree} of {} labels disagree", frames * 4);
    let duty: f32 = (0..frames).map(|t| f.frame(t)[layout::CONTACTS.start]).sum::<f32>() / frames as f32;
    assert!((duty - 0.6).abs() < 0.08, "left heel duty {duty} against the planted 0.6");
}

#[test]
fn features_integrate_back_to_the_input_trajectory() {
    let walk = synth::walk(Gait::walk(12.0, 0.4));
    let f = features::extract(&walk.motion, Quirks::Corrected);
    let world = features::to_world(&f.data, f.placement, false);
    let mut worst = 0.0f32;
    for t in 0..f.frames() {
        for j in 1..JOINTS {
            worst = worst.max((world[t * JOINTS + j] - walk.motion.frame(t)[j]).length());
        }
    }
    assert!(worst < 1e-2, "integrated positions are {worst} units from the input");
}

#[test]
fn the_original_floor_quirk_lifts_the_floor_by_the_soft_minimum_offset() {
    let walk = synth::walk(Gait::walk(11.0, 0.0));
    let toes = |q| {
        let f = features::extract(&walk.motion, q);
        let lower_toe: Vec<f32> = (0..f.frames())
            .map(|t| {
                let y = |j| f.frame(t)[layout::joint(j)][1];
                y(joint::LEFT_TOE).min(y(joint::RIGHT_TOE))
            })
            .collect();
        let lo = lower_toe.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = lower_toe.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        (lo, hi - lo)
    };
    let (corrected, _) = toes(Quirks::Corrected);
    assert!(corrected.abs() < 1e-5, "corrected floor leaves the lowest toe at {corrected}");
    // softmin(x) = min − log(0.5 + exp(min − max)) on the lower toe's height leaves the lowest toe at
    // log(0.5 + exp(−range)), in (−0.69, +0.41] as the spec's errata says (its formula drops this sign).
    // The last frame has no features, hence the tolerance.
    let (original, range) = toes(Quirks::Original);
    let expect = (0.5 + (-range).exp()).ln();
    assert!((original - expect).abs() < 0.02, "original floor leaves the lowest toe at {original}, expected {expect}");
}

#[test]
fn short_windows_are_padded_with_still_frames() {
    let walk = synth::walk(Gait { seconds: 2.0, ..Gait::walk(10.0, 0.0) });
    let f = features::extract(&walk.motion, Quirks::Original);
    let n = f.frames();
    let windows = window::windows(&f, Windowing::default(), Quirks::Original);
    assert_eq!(windows.len(), 1);
    let w = 240;
    let before = (w - n) / 2 + (w - n) % 2;
    let data = &windows[0].data;
    let at = |c: usize, t: usize| data[c * w + t];
    for c in layout::ROOT_MOTION {
        assert_eq!(at(c, 0), 0.0);
        assert_eq!(at(c, w - 1), 0.0);
        assert_eq!(at(c, before), f.frame(0)[c]);
    }
    for c in layout::POSITIONS.chain(layout::CONTACTS) {
        assert_eq!(at(c, 0), f.frame(0)[c]);
        assert_eq!(at(c, w - 1), f.frame(n - 1)[c]);
    }
}

#[test]
fn normalisation_follows_the_original_formula() {
    let walk = synth::walk(Gait::walk(11.0, 0.3));
    let f = features::extract(&walk.motion, Quirks::Corrected);
    let windows: Vec<f32> =
        window::windows(&f, Windowing::default(), Quirks::Corrected).into_iter().flat_map(|w| w.data).collect();
    let stats = Normalisation::of(&windows, 240);
    let all: Vec<f64> = windows.iter().map(|&x| f64::from(x)).collect();
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let pooled = (all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / all.len() as f64).sqrt() as f32;
    assert!((stats.std[layout::joint(1).start] - pooled).abs() < 1e-4 * pooled);
    for c in layout::foot_channels() {
        assert!((stats.std[c] - 0.9 * pooled).abs() < 1e-4 * pooled);
    }
    for c in layout::CONTACTS {
        assert_eq!((stats.mean[c], stats.std[c]), (0.5, 0.5));
    }
    for c in layout::ROOT_MOTION {
        assert_eq!(stats.mean[c], 0.0);
    }
    assert_eq!(stats.mean.len(), CHANNELS);
}

#[test]
fn a_mirrored_walk_turns_the_other_way_on_swapped_feet() {
    let walk = synth::walk(Gait::walk(9.0, 0.4));
    let f = features::extract(&walk.motion, Quirks::Corrected);
    let m = features::extract(&walk.motion.mirrored(), Quirks::Corrected);
    let left_right = [
        (joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG),
        (joint::LEFT_HAND, joint::RIGHT_HAND),
        (joint::LEFT_TOE, joint::RIGHT_TOE),
    ];
    for t in interior(f.frames()) {
        let (a, b) = (f.frame(t), m.frame(t));
        let close = |x: f32, y: f32| (x - y).abs() < 1e-3;
        assert!(close(b[layout::ROOT_YAW], -a[layout::ROOT_YAW]), "frame {t}: yaw");
        let (va, vb) = (&a[layout::ROOT_VELOCITY], &b[layout::ROOT_VELOCITY]);
        assert!(close(vb[0], -va[0]) && close(vb[1], va[1]), "frame {t}: velocity");
        let (ca, cb) = (&a[layout::CONTACTS], &b[layout::CONTACTS]);
        assert_eq!([cb[0], cb[1], cb[2], cb[3]], [ca[2], ca[3], ca[0], ca[1]], "frame {t}: contacts");
        for (l, r) in left_right {
            let (pl, pr) = (&a[layout::joint(l)], &b[layout::joint(r)]);
            assert!(close(pr[0], -pl[0]) && close(pr[1], pl[1]) && close(pr[2], pl[2]), "frame {t}: joint {l}");
        }
    }
}

/// The windows of `data` in split `s` (0 training, 1 validation), in order.
fn split(data: &Dataset, s: u8) -> Vec<Vec<f32>> {
    (0..data.len()).filter(|&n| data.window_split[n] == s).map(|n| data.window(n).to_vec()).collect()
}

/// `data` written to a file of its own and read back. Written again, it is the same bytes (the
/// metadata comes from a hash map, whose order changes from one map to the next).
fn written_and_read(data: &Dataset, name: &str) -> Dataset {
    let path = std::env::temp_dir().join(format!("manifold-{name}-{}.safetensors", std::process::id()));
    manifold_motion::dataset::write(data, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for _ in 0..3 {
        manifold_motion::dataset::write(data, &path).unwrap();
        assert!(std::fs::read(&path).unwrap() == bytes, "{name}: the dataset written again has other bytes");
    }
    let read = manifold_motion::dataset::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    read
}

/// An augmented dataset against the plain one: every validation window as it was, every training
/// window changed.
fn assert_only_training_windows_changed(plain: &Dataset, augmented: &Dataset, what: &str) {
    let (changed, train) = training_windows_changed(plain, augmented, what);
    assert!(changed == train, "{changed} of {train} training windows {what}");
}

/// How many of the training windows an augmentation changed, of how many, after checking that it
/// left every validation window as it was (and that there are some).
fn training_windows_changed(plain: &Dataset, augmented: &Dataset, what: &str) -> (usize, usize) {
    assert_eq!(plain.len(), augmented.len());
    let (mut held, mut changed) = (0, 0);
    for n in 0..plain.len() {
        if plain.window_split[n] == 1 {
            assert_eq!(plain.window(n), augmented.window(n), "validation window {n} was {what}");
            held += 1;
        } else {
            changed += usize::from(plain.window(n) != augmented.window(n));
        }
    }
    assert!(held > 0, "no validation windows");
    (changed, plain.len() - held)
}

/// Length augmentation: each training clip in a body of its own, every bone within ±10 % of the
/// canonical length and left and right alike, drawn from the clip's name (so a dataset prepares the
/// same twice); validation windows stay in the canonical body, and the dataset says it was jittered.
#[test]
fn bone_jitter_gives_each_training_clip_a_symmetric_body_and_leaves_validation_alone() {
    use manifold_motion::dataset::PrepareOptions;
    use manifold_motion::retarget::jittered_bone_lengths;

    let (a, b) = (jittered_bone_lengths(0.1, 7), jittered_bone_lengths(0.1, 8));
    assert_eq!(a, jittered_bone_lengths(0.1, 7), "the same seed gives the same body");
    assert_ne!(a, b, "another seed gives another body");
    for j in 2..JOINTS {
        let rest = canonical::bone_length(j);
        assert!((a[j] / rest - 1.0).abs() <= 0.1 + 1e-6, "{}: {} against {rest}", canonical::NAMES[j], a[j]);
        let m = canonical::MIRROR[j];
        let (factor, mirror) = (a[j] / rest, a[m] / canonical::bone_length(m));
        assert!((factor - mirror).abs() < 1e-6, "{}: ×{factor}, its mirror ×{mirror}", canonical::NAMES[j]);
    }
    let factors: Vec<f32> = (2..JOINTS).map(|j| a[j] / canonical::bone_length(j)).collect();
    let spread = factors.iter().cloned().fold(f32::MIN, f32::max) - factors.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 0.05, "the bones share one factor: {factors:?}");

    let walk = synth::walk(Gait::walk(11.0, 0.3));
    let body = walk.motion.with_bone_lengths(&a);
    for f in (0..body.frames()).step_by(37) {
        for (j, &want) in a.iter().enumerate().skip(2) {
            let length = (body.frame(f)[j] - body.frame(f)[canonical::PARENTS[j].unwrap()]).length();
            assert!((length - want).abs() < 1e-4, "frame {f} bone {j}: {length} against {want}");
        }
    }

    let (plain, jittered) = augmented(PrepareOptions { bone_jitter: 0.1, ..PrepareOptions::default() }, "jittered");
    assert_ne!(plain.mean, jittered.mean, "the normalisation is of the jittered training windows");
    assert_eq!(jittered.bone_jitter, 0.1);
}

/// The synthetic set, mirrored, plainly and with the augmentation in `options`, which must change
/// every training window and no validation window, the same way twice; the augmented set is
/// returned as written and read back, for the caller to check what it records.
fn augmented(options: manifold_motion::dataset::PrepareOptions, what: &str) -> (Dataset, Dataset) {
    use manifold_motion::dataset::{self, PrepareOptions};
    let options = PrepareOptions { mirror: true, ..options };
    let plain = dataset::synthetic(&PrepareOptions { mirror: true, ..PrepareOptions::default() });
    let changed = dataset::synthetic(&options);
    assert_only_training_windows_changed(&plain, &changed, what);
    assert!(dataset::synthetic(&options).windows == changed.windows, "the same clips are {what} the same twice");
    let read = written_and_read(&changed, &what.replace(' ', "-"));
    assert!(read.windows == changed.windows, "the {what} windows changed on disk");
    (plain, read)
}

/// Turning augmentation: a walk and a stand turned at a steady 0.01 rad a frame differ from the
/// originals in the turning channel alone, by that rate, away from the heading filter's edges; the
/// drawn rates swing both ways within their peak; `prepare` turns training windows only, the same
/// twice, and the dataset says so.
#[test]
fn turning_changes_the_turning_channel_alone_and_only_training_windows() {
    use manifold_motion::dataset::PrepareOptions;
    use manifold_motion::retarget::turning_rates;

    for speed in [11.0, 0.0] {
        let motion = synth::walk(Gait::walk(speed, 0.2)).motion;
        let turned = motion.turned(&vec![0.01; motion.frames()]);
        let (a, b) = (features::extract(&motion, Quirks::Corrected), features::extract(&turned, Quirks::Corrected));
        assert_eq!(a.frames(), b.frames());
        let (mut worst_pose, mut worst_step, mut contacts) = (0.0f32, 0.0f32, 0);
        for t in interior(a.frames()) {
            let (fa, fb) = (a.frame(t), b.frame(t));
            let extra = fb[layout::ROOT_YAW] - fa[layout::ROOT_YAW];
            assert!((extra.abs() - 0.01).abs() < 2e-4, "speed {speed} frame {t}: turning {extra} more, not ±0.01");
            for c in layout::POSITIONS.chain(layout::ROOT_VELOCITY) {
                let d = (fa[c] - fb[c]).abs();
                if layout::POSITIONS.contains(&c) {
                    worst_pose = worst_pose.max(d)
                } else {
                    worst_step = worst_step.max(d)
                }
            }
            contacts += layout::CONTACTS.filter(|&c| fa[c] != fb[c]).count();
        }
        // The heading filter sees the turned facing a little differently: 0.02 units is about 1 mm.
        assert!(
            worst_pose < 0.02 && worst_step < 1e-3,
            "speed {speed}: pose off by {worst_pose}, step by {worst_step}"
        );
        assert!(contacts * 50 < 4 * interior(a.frames()).len(), "speed {speed}: {contacts} contact labels changed");
        let first = motion.frame(0);
        assert!(turned.frame(0).iter().zip(first).all(|(p, q)| (*p - *q).length() < 1e-6), "frame 0 moved");
    }

    let rates = turning_rates(90f32.to_radians(), 5, 600, 1.0 / 60.0);
    let peak = 90f32.to_radians() / 60.0;
    assert!(rates.iter().all(|r| r.abs() <= peak + 1e-7), "a rate above the peak");
    assert!(rates.iter().any(|&r| r > 0.0) && rates.iter().any(|&r| r < 0.0), "10 s of rates turn one way only");
    assert_eq!(rates, turning_rates(90f32.to_radians(), 5, 600, 1.0 / 60.0), "the same seed turns the same");
    assert_ne!(rates, turning_rates(90f32.to_radians(), 6, 600, 1.0 / 60.0), "another seed turns otherwise");

    let (_, turned) = augmented(PrepareOptions { turning: 90.0, ..PrepareOptions::default() }, "turned");
    assert_eq!(turned.turning, 90.0);
}

/// Arm mixing: every arm bone of the mixed motion points, in its torso, as the donor's does in the
/// donor's, at the donor's length, with the donor's frames played forwards and back; every other
/// joint is the motion's own. The donor is drawn with the asked probability, never the clip itself,
/// and as itself or its mirror image; `prepare` mixes training windows only, the same twice, and the
/// dataset says so.
#[test]
fn arm_mixing_moves_the_arms_alone_in_the_torso_and_only_in_training_windows() {
    use manifold_motion::dataset::{self, PrepareOptions};
    use manifold_motion::retarget::{ARMS, CanonicalMotion, arm_donor, torso};

    let motion = synth::walk(Gait::walk(11.0, 0.3)).motion;
    let run = synth::walk(Gait::walk(14.0, -0.5)).motion;
    let donor = CanonicalMotion::new(run.positions[40 * JOINTS..45 * JOINTS].to_vec(), run.frame_time);
    let mixed = motion.with_arms_of(&donor, 2);
    assert_eq!(mixed.frames(), motion.frames());
    let mut moved = 0.0f32;
    for f in 0..motion.frames() {
        let (own, out) = (motion.frame(f), mixed.frame(f));
        let theirs = donor.frame([2, 3, 4, 3, 2, 1, 0, 1][f % 8]);
        for j in 0..JOINTS {
            if !ARMS.contains(&j) {
                assert_eq!(out[j], own[j], "frame {f}: {} moved", canonical::NAMES[j]);
                continue;
            }
            let p = canonical::PARENTS[j].unwrap();
            let (got, want) =
                (torso(out).transpose() * (out[j] - out[p]), torso(theirs).transpose() * (theirs[j] - theirs[p]));
            assert!((got - want).length() < 1e-4, "frame {f} {}: {got} in the torso, not {want}", canonical::NAMES[j]);
            moved = moved.max((out[j] - own[j]).length());
        }
    }
    assert!(moved > 1.0, "the arms barely changed ({moved} units at most)");
    assert_eq!(motion.with_arms_of(&CanonicalMotion::new(Vec::new(), 0.1), 0), motion);

    // Drawn with the probability asked for, never the clip itself, and seeded.
    assert!((0..200).all(|seed| arm_donor(0.0, seed, Some(0), 9).is_none()));
    let drawn: Vec<_> = (0..400).filter_map(|seed| arm_donor(0.5, seed, Some(3), 9)).collect();
    assert!((160..240).contains(&drawn.len()), "{} of 400 versions took arms at 0.5", drawn.len());
    assert!(drawn.iter().all(|d| d.index < 9 && d.index != 3 && (0.0..1.0).contains(&d.start)));
    assert!((0..9).filter(|&i| i != 3).all(|i| drawn.iter().any(|d| d.index == i)), "a donor never drawn");
    assert_eq!(arm_donor(1.0, 7, Some(0), 1), None, "a lone clip has no one to take arms from");
    assert!(drawn.iter().any(|d| d.mirrored) && drawn.iter().any(|d| !d.mirrored), "donors come mirrored and not");

    let (plain, mixed) = augmented(PrepareOptions { arm_mix: 1.0, ..PrepareOptions::default() }, "given other arms");
    assert_eq!(mixed.arm_mix, 1.0);
    let half = dataset::synthetic(&PrepareOptions { mirror: true, arm_mix: 0.5, ..PrepareOptions::default() });
    let (changed, train) = training_windows_changed(&plain, &half, "given other arms");
    assert!(changed * 5 > train && changed * 5 < 4 * train, "{changed} of {train} training windows mixed at 0.5");
    assert_eq!(plain.arm_mix, 0.0);
}

/// Reversal augmentation: a turning walk played backwards has, at each frame, the pose of the
/// matching frame counted from the end, and its root motion (velocity and turning) reversed in
/// sign, with the contacts where they were; the draw plays about the asked fraction backwards, and
/// `prepare` reverses training windows only, the same twice, and the dataset says so.
#[test]
fn reversal_plays_the_frames_backwards_and_turns_the_root_motion_round() {
    use manifold_motion::dataset::{self, PrepareOptions};
    use manifold_motion::retarget::plays_backwards;

    let motion = synth::walk(Gait::walk(11.0, 0.3)).motion;
    let back = motion.reversed();
    assert_eq!(back.frames(), motion.frames());
    assert_eq!(back.reversed(), motion, "played backwards twice is the motion itself");
    let (a, b) = (features::extract(&motion, Quirks::Corrected), features::extract(&back, Quirks::Corrected));
    // Features end a frame before the motion (each frame holds the step to the next).
    let last = a.frames();
    let (mut worst_pose, mut worst_step, mut contacts) = (0.0f32, 0.0f32, 0);
    for t in interior(a.frames()) {
        let (fa, fb) = (a.frame(last - t), b.frame(t));
        for c in layout::POSITIONS {
            worst_pose = worst_pose.max((fa[c] - fb[c]).abs());
        }
        // Frame t's step backwards is the step that led into frame last − t, seen from there.
        let before = a.frame(last - t - 1);
        for c in layout::ROOT_MOTION {
            worst_step = worst_step.max((before[c] + fb[c]).abs());
        }
        contacts += layout::CONTACTS.filter(|&c| before[c] != fb[c]).count();
    }
    let forward: f32 = interior(a.frames()).map(|t| a.frame(t)[layout::ROOT_VELOCITY.end - 1]).sum();
    assert!(forward > 20.0, "the walk goes forward by {forward} units in its interior");
    assert!(worst_pose < 1e-4 && worst_step < 2e-3, "pose off by {worst_pose}, step by {worst_step}");
    assert_eq!(contacts, 0, "contact labels changed when played backwards");

    assert!((0..200).all(|seed| !plays_backwards(0.0, seed)) && (0..200).all(|seed| plays_backwards(1.0, seed)));
    let drawn = (0..400).filter(|&seed| plays_backwards(0.5, seed)).count();
    assert!((160..240).contains(&drawn), "{drawn} of 400 versions backwards at 0.5");

    let (plain, reversed) = augmented(PrepareOptions { reverse: 1.0, ..PrepareOptions::default() }, "played backwards");
    assert_eq!(reversed.reverse, 1.0);
    let half = dataset::synthetic(&PrepareOptions { mirror: true, reverse: 0.5, ..PrepareOptions::default() });
    let (changed, train) = training_windows_changed(&plain, &half, "played backwards");
    assert!(changed * 5 > train && changed * 5 < 4 * train, "{changed} of {train} training windows backwards at 0.5");
    assert_eq!(plain.reverse, 0.0);
}

/// Root-motion weighting: the same windows, and at weight 4 the velocity and turning deviations
/// halved while every other channel's stays; the dataset records the weight.
#[test]
fn root_weight_divides_the_root_motion_deviations_alone() {
    use manifold_motion::dataset::{self, PrepareOptions};
    let plain = dataset::synthetic(&PrepareOptions::default());
    let weighted = dataset::synthetic(&PrepareOptions { root_weight: 4.0, ..PrepareOptions::default() });
    assert!(plain.windows == weighted.windows, "weighting changed the windows");
    assert_eq!(plain.mean, weighted.mean);
    for c in 0..CHANNELS {
        let want = if layout::ROOT_MOTION.contains(&c) { plain.std[c] / 2.0 } else { plain.std[c] };
        assert!((weighted.std[c] - want).abs() <= 1e-6 * want, "channel {c}: {} against {want}", weighted.std[c]);
    }
    let read = written_and_read(&weighted, "root-weight");
    assert_eq!((read.root_weight, read.std == weighted.std), (4.0, true));
    assert_eq!(plain.root_weight, 1.0);
}

/// The root-motion errors `eval` reports beside the world error: a known offset in the root's
/// velocity and in its turning is measured back exactly, and the world error grows from it while
/// the root-local error stays zero. The drift tells a steady offset from one that comes and goes.
#[test]
fn root_motion_errors_measure_the_velocity_and_turning_offsets() {
    use manifold_motion::metrics;
    let walk = features::extract(&synth::walk(Gait::walk(11.0, 0.3)).motion, Quirks::Corrected);
    let same = metrics::errors(&walk.data, &walk.data);
    assert_eq!((same.root_velocity, same.yaw_velocity, same.mpjpe_world), (0.0, 0.0, 0.0));
    let mut off = walk.data.clone();
    for t in 0..walk.frames() {
        let frame = &mut off[t * CHANNELS..(t + 1) * CHANNELS];
        frame[layout::ROOT_VELOCITY.start] += 0.03;
        frame[layout::ROOT_VELOCITY.start + 1] -= 0.04;
        frame[layout::ROOT_YAW] += 0.002;
    }
    let e = metrics::errors(&walk.data, &off);
    assert!((e.root_velocity - 0.05).abs() < 1e-6, "root velocity error {}", e.root_velocity);
    assert!((e.yaw_velocity - 0.002).abs() < 1e-6, "turning error {}", e.yaw_velocity);
    assert!(e.mpjpe < 1e-6 && e.mpjpe_world > 1.0, "local {} world {}", e.mpjpe, e.mpjpe_world);
    // A steady offset is all drift, signed as test less reference.
    let drift = (e.root_drift[0] - 0.03).abs().max((e.root_drift[1] + 0.04).abs());
    assert!(drift < 1e-6, "root drift {:?}", e.root_drift);
    assert!((e.root_drift_length() - 0.05).abs() < 1e-6 && (e.yaw_drift - 0.002).abs() < 1e-6);
    // The same offsets, their sign alternating frame by frame: as large an error, no drift, and
    // far less world error than the steady one.
    let mut wobble = walk.data.clone();
    for t in 0..walk.frames() {
        let sign = if t % 2 == 0 { 1.0 } else { -1.0 };
        let frame = &mut wobble[t * CHANNELS..(t + 1) * CHANNELS];
        frame[layout::ROOT_VELOCITY.start] += 0.03 * sign;
        frame[layout::ROOT_VELOCITY.start + 1] -= 0.04 * sign;
        frame[layout::ROOT_YAW] += 0.002 * sign;
    }
    let w = metrics::errors(&walk.data, &wobble);
    assert!((w.root_velocity - 0.05).abs() < 1e-6, "root velocity error {}", w.root_velocity);
    assert!(w.root_drift_length() < 0.05 / walk.frames() as f64 + 1e-6, "root drift {:?}", w.root_drift);
    assert!(w.yaw_drift.abs() < 0.002 / walk.frames() as f64 + 1e-6, "turning drift {}", w.yaw_drift);
    assert!(
        w.mpjpe_world < e.mpjpe_world / 10.0,
        "world {} against the steady offset's {}",
        w.mpjpe_world,
        e.mpjpe_world
    );
}

/// Turning the toes about the ankles raises a standing foot's toe at its own length, turning back
/// undoes it, and a foot in line with its shin, which gives no plane to turn in, is left alone.
#[test]
fn turned_toes_rise_keep_their_length_and_turn_back() {
    use glam::Vec3;
    use manifold_motion::retarget::turn_toes;
    let mut frame = vec![Vec3::ZERO; JOINTS];
    // The left foot falls 30° from the ankle under a straight shin; the right points down the shin.
    let foot = |pitch: f32| 2.0 * Vec3::new(0.0, -pitch.to_radians().sin(), pitch.to_radians().cos());
    frame[joint::LEFT_LEG] = Vec3::new(1.0, 5.0, 0.0);
    frame[joint::LEFT_FOOT] = Vec3::new(1.0, 1.0, 0.0);
    frame[joint::LEFT_TOE] = frame[joint::LEFT_FOOT] + foot(30.0);
    frame[joint::RIGHT_LEG] = Vec3::new(-1.0, 5.0, 0.0);
    frame[joint::RIGHT_FOOT] = Vec3::new(-1.0, 1.0, 0.0);
    frame[joint::RIGHT_TOE] = Vec3::new(-1.0, -1.0, 0.0);
    let before = frame.clone();
    turn_toes(&mut frame, 20f32.to_radians());
    let raised = frame[joint::LEFT_TOE] - frame[joint::LEFT_FOOT];
    assert!((raised - foot(10.0)).length() < 1e-5, "a 30° foot turned 20° points along {raised}");
    assert_eq!(frame[joint::RIGHT_TOE], before[joint::RIGHT_TOE]);
    for j in (0..JOINTS).filter(|&j| j != joint::LEFT_TOE) {
        assert_eq!(frame[j], before[j], "joint {j} moved");
    }
    turn_toes(&mut frame, -20f32.to_radians());
    assert!((frame[joint::LEFT_TOE] - before[joint::LEFT_TOE]).length() < 1e-5);
}

/// Tempo augmentation: a walk played 1.25 times as fast keeps the poses of the frames it lands on,
/// has a frame for every 1.25 of the capture's, and steps 1.25 times as far a frame; the drawn rates
/// lie in [1/(1 + a), 1 + a], as many below 1 as above; `prepare` plays training windows only at
/// another tempo, the same twice, and the dataset records the amount.
#[test]
fn tempo_plays_training_clips_faster_and_slower() {
    use manifold_motion::dataset::{self, PrepareOptions};
    use manifold_motion::retarget::tempo_rate;

    let motion = synth::walk(Gait::walk(11.0, 0.0)).motion;
    assert!(motion.at_tempo(1.0).positions == motion.positions);
    let fast = motion.at_tempo(1.25);
    let n = motion.frames();
    assert_eq!(fast.frames(), ((n - 1) as f32 / 1.25) as usize + 1);
    for (f, captured) in [(4, 5), (8, 10), (12, 15)] {
        for (p, q) in fast.frame(f).iter().zip(motion.frame(captured)) {
            assert!((*p - *q).length() < 1e-4, "frame {f} is the capture's frame {captured}");
        }
    }
    let step = |m: &manifold_motion::retarget::CanonicalMotion| {
        let f = features::extract(m, Quirks::Corrected);
        let frames = interior(f.frames());
        let count = frames.len() as f32;
        frames.map(|t| f.frame(t)[layout::ROOT_VELOCITY].iter().map(|v| v * v).sum::<f32>().sqrt()).sum::<f32>() / count
    };
    let ratio = step(&fast) / step(&motion);
    assert!((ratio - 1.25).abs() < 0.02, "the root steps {ratio} times as far a frame");

    let rates: Vec<f32> = (0..400).map(|seed| tempo_rate(0.2, seed)).collect();
    assert!(rates.iter().all(|r| (1.0 / 1.2 - 1e-6..=1.2 + 1e-6).contains(r)), "{rates:?}");
    let slower = rates.iter().filter(|&&r| r < 1.0).count();
    assert!((160..240).contains(&slower), "{slower} of 400 versions slower at 0.2");

    // A clip at another tempo has other frames, so other windows: the validation windows are the
    // plain set's, in order, and the training ones differ.
    let options = PrepareOptions { mirror: true, tempo: 0.2, ..PrepareOptions::default() };
    let plain = dataset::synthetic(&PrepareOptions { mirror: true, ..PrepareOptions::default() });
    let changed = dataset::synthetic(&options);
    assert!(!split(&plain, 1).is_empty() && split(&plain, 1) == split(&changed, 1), "validation windows changed");
    // Every training window that starts at the same frame of the same clip version in both sets
    // holds other frames, and there are such windows in every clip.
    let key = |d: &Dataset, n: usize| (d.window_file[n], d.window_start[n], d.window_mirrored[n]);
    let mut pairs = 0;
    for n in (0..changed.len()).filter(|&n| changed.window_split[n] == 0) {
        if let Some(m) = (0..plain.len()).find(|&m| key(&plain, m) == key(&changed, n)) {
            assert!(plain.window(m) != changed.window(n), "training window {:?} played as captured", key(&changed, n));
            pairs += 1;
        }
    }
    let training_clips: std::collections::HashSet<(i32, u8)> = (0..plain.len())
        .filter(|&m| plain.window_split[m] == 0)
        .map(|m| (plain.window_file[m], plain.window_mirrored[m]))
        .collect();
    assert!(pairs >= training_clips.len(), "{pairs} windows compared over {} clip versions", training_clips.len());
    assert!(dataset::synthetic(&options).windows == changed.windows, "the same clips play at the same tempo twice");
    let read = written_and_read(&changed, "tempo");
    assert_eq!((read.tempo, plain.tempo, read.windows == changed.windows), (0.2, 0.0, true));
}

/// Shoulder augmentation: each arm moves as one piece, so that every bone keeps its length and the
/// arm its pose, while the bone from the neck to each shoulder turns by its turn in the torso's
/// frame; no turn changes nothing; the drawn turns stay within the most asked; `prepare` changes
/// training windows only, the same twice, and the dataset records the angle.
#[test]
fn shoulder_jitter_hangs_the_arms_elsewhere_on_the_chest() {
    use glam::{Quat, Vec3};
    use manifold_motion::dataset::{self, PrepareOptions};
    use manifold_motion::retarget::{shoulder_turns, torso};

    let motion = synth::walk(Gait::walk(11.0, 0.0)).motion;
    let same = motion.with_shoulders_turned([Quat::IDENTITY; 2]);
    assert!(same.positions.iter().zip(&motion.positions).all(|(a, b)| (*a - *b).length() < 1e-5), "no turn moves");
    let turns = [Quat::from_rotation_z(0.3), Quat::from_rotation_x(-0.2)];
    let moved = motion.with_shoulders_turned(turns);
    for f in [0, motion.frames() / 2, motion.frames() - 1] {
        let (before, after) = (motion.frame(f), moved.frame(f));
        for j in 2..JOINTS {
            let p = manifold_motion::canonical::PARENTS[j].unwrap();
            let (a, b) = ((before[j] - before[p]).length(), (after[j] - after[p]).length());
            assert!((a - b).abs() < 1e-4, "frame {f}: bone {j} from {a} to {b}");
        }
        let frame = torso(before);
        assert!(torso(after).abs_diff_eq(frame, 1e-5), "the torso stays");
        for (turn, shoulder) in turns.iter().zip([joint::LEFT_ARM, joint::RIGHT_ARM]) {
            let bone = |pose: &[Vec3]| frame.transpose() * (pose[shoulder] - pose[joint::NECK]);
            assert!((bone(after) - *turn * bone(before)).length() < 1e-4, "frame {f}: shoulder {shoulder}");
            let hand = shoulder + 2;
            let arm = |pose: &[Vec3]| pose[hand] - pose[shoulder];
            assert!((arm(after) - arm(before)).length() < 1e-4, "frame {f}: the arm's pose");
        }
        assert_eq!(after[..joint::LEFT_ARM], before[..joint::LEFT_ARM], "frame {f}: the body below");
    }
    let angles: Vec<f32> =
        (0..400).flat_map(|seed| shoulder_turns(15.0, seed)).map(|q| q.to_axis_angle().1.to_degrees()).collect();
    assert!(angles.iter().all(|&a| a <= 15.0 + 1e-3), "{angles:?}");
    assert!(angles.iter().any(|&a| a > 12.0) && angles.iter().any(|&a| a < 3.0), "the angles spread");

    let options = PrepareOptions { mirror: true, shoulder_jitter: 15.0, ..PrepareOptions::default() };
    let plain = dataset::synthetic(&PrepareOptions { mirror: true, ..PrepareOptions::default() });
    let changed = dataset::synthetic(&options);
    assert!(!split(&plain, 1).is_empty() && split(&plain, 1) == split(&changed, 1), "validation windows changed");
    assert!(split(&plain, 0) != split(&changed, 0), "the training windows kept their shoulders");
    assert!(dataset::synthetic(&options).windows == changed.windows, "the same shoulders twice");
    let read = written_and_read(&changed, "shoulders");
    assert_eq!((read.shoulder_jitter, plain.shoulder_jitter, read.windows == changed.windows), (15.0, 0.0, true));
}

/// The shoulders in the canonical shape: a synthetic walk, whose shoulders sit where the canonical
/// skeleton's T-pose has them (9° under the line across), hangs them as the canonical body does
/// (20.5°). Nothing but the arms moves, each arm moves whole, the chest's frame stays where it was,
/// and the inverse turn puts every joint back.
#[test]
fn canonical_shoulders_hang_lower_move_each_arm_whole_and_turn_back() {
    use glam::Vec3;
    use manifold_motion::retarget::{ARMS, canonical_shoulders, chest, turn_shoulders};
    let walk = synth::walk(Gait::walk(11.0, 0.3)).motion;
    let under = |d: Vec3| (-d.y).asin().to_degrees();
    let before = walk.hanging_shoulders().expect("the synthetic walk's arms hang");
    assert!((under(before) - 8.8).abs() < 0.5, "the walk's shoulders {}° under the line across", under(before));
    let turned = walk.with_canonical_shoulders();
    let after = turned.hanging_shoulders().unwrap();
    assert!((under(after) - under(canonical_shoulders())).abs() < 0.01, "turned to {}°", under(after));
    for f in 0..walk.frames() {
        let (a, b) = (walk.frame(f), turned.frame(f));
        for j in (0..JOINTS).filter(|j| !ARMS.contains(j)) {
            assert_eq!(a[j], b[j], "frame {f}: {} moved", canonical::NAMES[j]);
        }
        for j in ARMS.filter(|&j| j != joint::LEFT_ARM && j != joint::RIGHT_ARM) {
            let p = canonical::PARENTS[j].unwrap();
            assert!(((b[j] - b[p]) - (a[j] - a[p])).length() < 1e-5, "frame {f}: {} turned", canonical::NAMES[j]);
        }
        let moved = (chest(b) - chest(a)).to_cols_array().iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(moved < 1e-5, "frame {f}: the chest's frame moved by {moved}");
        for shoulder in [joint::LEFT_ARM, joint::RIGHT_ARM] {
            let length = |p: &[Vec3]| (p[shoulder] - p[joint::NECK]).length();
            assert!(
                (length(b) - length(a)).abs() < 0.03,
                "frame {f}: {} bone {} → {}",
                canonical::NAMES[shoulder],
                length(a),
                length(b)
            );
        }
    }
    let mut back = turned.positions.clone();
    turn_shoulders(&mut back, turned.shoulder_turn.inverse());
    let worst = back.iter().zip(&walk.positions).map(|(x, y)| (*x - *y).length()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "turned back {worst} units off");
}
