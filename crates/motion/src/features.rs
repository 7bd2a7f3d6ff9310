//! The original's 73-channel export (spec §1.3, steps 4–12) and the way back to world space.
//!
//! Input is canonical motion at the model rate (60 fps by default); output has one frame fewer,
//! because velocities and contacts look one frame ahead.

use glam::{Quat, Vec3};

use crate::canonical::{JOINTS, joint};
use crate::layout::{self, CHANNELS};
use crate::retarget::CanonicalMotion;

/// The version of the features this build computes from a clip. Datasets and checkpoints record it,
/// so that windows computed by an earlier build are not trained on, or a model described, as if
/// they were this build's. What each version changed:
/// - 1: every build before the version was recorded (a dataset or checkpoint without one).
/// - 2: the floor under a rig without toe joints lies under its standing toes when its lowest point
///   lies far under them (`floor_height`). The same features as 1 on every rig with toe joints,
///   and under [`Quirks::Original`].
pub const VERSION: u32 = 2;

/// The metadata key datasets and checkpoints record [`VERSION`] under.
pub const VERSION_KEY: &str = "features_version";

/// The features version a dataset or checkpoint records (`recorded`, its [`VERSION_KEY`]): 1 where
/// none is (a file from before it was recorded). A version newer than this build's, 0 or text that
/// is not a number is the error's text.
pub fn read_version(recorded: Option<&str>) -> Result<u32, String> {
    let Some(text) = recorded else { return Ok(1) };
    match text.parse::<u32>() {
        Ok(v @ 1..=VERSION) => Ok(v),
        Ok(v) if v > VERSION => Err(format!(
            "metadata `{VERSION_KEY}` is {v}: written by a newer build than this one, which computes features \
             {VERSION}; use that build"
        )),
        _ => Err(format!("metadata `{VERSION_KEY}` is {text:?}, not a version of 1 or more")),
    }
}

/// Why windows of features `version` cannot stand beside clips this build reads, or `None` where
/// they are this build's.
pub fn earlier_windows(version: u32) -> Option<String> {
    (version != VERSION).then(|| {
        format!(
            "prepared by an earlier build, in features {version} ({}); this build computes features {VERSION}: \
             prepare it again with this build",
            changes_since(version)
        )
    })
}

/// What a version after 1 changed.
struct Change {
    /// In a clause, for messages.
    what: &'static str,
    /// Whether it changed the features of a rig whose toes are joints.
    toe_joint_rigs: bool,
}

/// `CHANGES[v - 2]` is version `v`'s.
const CHANGES: [Change; VERSION as usize - 1] = [Change {
    what: "features 2 put the floor of a rig without toe joints under its standing toes, not at its lowest point",
    toe_joint_rigs: false,
}];

fn changes_after(version: u32) -> &'static [Change] {
    CHANGES.get((version.max(1) - 1) as usize..).unwrap_or_default()
}

/// What changed between features `version` and this build's, for a message about data or a model
/// computed by an earlier build; empty for this build's own.
pub fn changes_since(version: u32) -> String {
    changes_after(version).iter().map(|c| c.what).collect::<Vec<_>>().join("; ")
}

/// Whether anything changed since `version` for a rig whose toes are joints: where nothing did,
/// windows of such rigs computed by that version are this build's.
pub fn changed_for_toe_joints_since(version: u32) -> bool {
    changes_after(version).iter().any(|c| c.toe_joint_rigs)
}

/// Where the original deliberately or accidentally differs from the obvious rule (spec §1.13).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Quirks {
    /// Floor at the lowest heel or toe; windows that cover the clip without short tails.
    #[default]
    Corrected,
    /// Exactly the original export, which the released weights were trained on: the floor from the
    /// wrong joint indices and the soft minimum that lifts it about 0.2–0.7 units (§1.3 quirks A and B),
    /// and window starts `range(0, L − 30, 120)`, which pads short tails and drops clips under 30 frames.
    Original,
}

impl Quirks {
    pub const fn name(self) -> &'static str {
        match self {
            Quirks::Corrected => "corrected",
            Quirks::Original => "original",
        }
    }
}

/// The world placement that the features remove: putting it back restores the input's positions.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Placement {
    /// Height subtracted from every joint.
    pub floor: f32,
    /// Heading of the first frame's forward direction, atan2(x, z).
    pub heading: f32,
    /// The reference joint's position in the first frame.
    pub origin: Vec3,
    /// Radians the toes were turned about the ankles to give the feet the canonical shape
    /// ([`CanonicalMotion::with_canonical_feet`]); [`to_world`] turns them back.
    pub toe_turn: f32,
    /// The turn given the shoulders to put them in the canonical shape
    /// ([`CanonicalMotion::with_canonical_shoulders`]); [`to_world`] turns them back.
    pub shoulder_turn: Quat,
}

/// A clip's features: (frames, CHANNELS), frame-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    pub data: Vec<f32>,
    pub frame_time: f64,
    pub placement: Placement,
}

impl Features {
    pub fn frames(&self) -> usize {
        self.data.len() / CHANNELS
    }

    pub fn frame(&self, f: usize) -> &[f32] {
        &self.data[f * CHANNELS..(f + 1) * CHANNELS]
    }
}

/// The 73-channel features of `motion`, which needs at least 2 frames.
pub fn extract(motion: &CanonicalMotion, quirks: Quirks) -> Features {
    let frames = motion.frames();
    let mut p = motion.positions.clone();

    // 4. Floor placement.
    let floor = floor_height(motion, quirks);
    for v in &mut p {
        v.y -= floor;
    }

    // 5. The reference joint: the hips on the ground, smoothed (σ = 3 frames).
    let hips: Vec<Vec3> = (0..frames).map(|f| p[f * JOINTS + joint::HIPS] * Vec3::new(1.0, 0.0, 1.0)).collect();
    let reference = gaussian_filter(&hips, 3.0);
    for f in 0..frames {
        p[f * JOINTS + joint::REFERENCE] = reference[f];
    }

    // 6. Contacts: slow and low, per heel and toe.
    let contacts = contacts(&p, frames);

    // 7. Root velocity in the world frame.
    let velocity: Vec<Vec3> = reference.windows(2).map(|w| w[1] - w[0]).collect();

    // 8. Remove the translation (x and z only).
    for f in 0..frames {
        let r = reference[f];
        for v in &mut p[f * JOINTS..(f + 1) * JOINTS] {
            v.x -= r.x;
            v.z -= r.z;
        }
    }

    // 9. Forward direction from hips and shoulders, smoothed over σ = 20 frames.
    let heading = headings(&p, frames);

    // 10. Remove the Y rotation: R_t turns forward_t onto +Z.
    let rotation: Vec<Quat> = heading.iter().map(|&h| Quat::from_rotation_y(-h)).collect();
    for f in 0..frames {
        for v in &mut p[f * JOINTS..(f + 1) * JOINTS] {
            *v = rotation[f] * *v;
        }
    }

    // 11–12. Assemble: positions, local root velocity (R_{t+1} · v_t), yaw velocity, contacts.
    let mut data = Vec::with_capacity((frames - 1) * CHANNELS);
    for f in 0..frames - 1 {
        for v in &p[f * JOINTS..(f + 1) * JOINTS] {
            data.extend([v.x, v.y, v.z]);
        }
        let local = rotation[f + 1] * velocity[f];
        data.extend([local.x, local.z, wrap_angle(heading[f] - heading[f + 1])]);
        data.extend(contacts[f]);
    }
    let placement = Placement {
        floor,
        heading: heading[0],
        origin: reference[0],
        toe_turn: motion.toe_turn,
        shoulder_turn: motion.shoulder_turn,
    };
    Features { data, frame_time: motion.frame_time, placement }
}

/// Step 6: each heel's and toe's contact between each frame and the next, 1 where it is slow and
/// low, of positions `p` `(frames, JOINTS)` above the floor.
fn contacts(p: &[Vec3], frames: usize) -> Vec<[f32; 4]> {
    let mut contacts = vec![[0.0f32; 4]; frames.saturating_sub(1)];
    for (f, c) in contacts.iter_mut().enumerate() {
        for (k, &j) in layout::CONTACT_JOINTS.iter().enumerate() {
            c[k] = f32::from(u8::from(in_contact(k, p[f * JOINTS + j], p[(f + 1) * JOINTS + j])));
        }
    }
    contacts
}

/// Step 9: the heading, atan2(x, z), of each frame's forward direction, square to the hips and the
/// shoulders, smoothed over σ = 20 frames.
fn headings(p: &[Vec3], frames: usize) -> Vec<f32> {
    let forward: Vec<Vec3> = (0..frames)
        .map(|f| {
            let q = &p[f * JOINTS..(f + 1) * JOINTS];
            let across = (q[joint::LEFT_UP_LEG] - q[joint::RIGHT_UP_LEG]) + (q[joint::LEFT_ARM] - q[joint::RIGHT_ARM]);
            across.normalize_or_zero().cross(Vec3::Y)
        })
        .collect();
    gaussian_filter(&forward, 20.0).iter().map(|f| f.x.atan2(f.z)).collect()
}

/// Whether contact `k` of [`layout::CONTACT_JOINTS`] holds between two frames, given its joint's
/// position above the floor in each: slow and low (spec §1.3 step 6).
pub(crate) fn in_contact(k: usize, now: Vec3, next: Vec3) -> bool {
    (next - now).length_squared() < layout::CONTACT_SPEED2 && now.y < layout::CONTACT_HEIGHTS[k]
}

/// How far under a clip's standing toes its lowest heel or toe may lie and still be taken for the
/// floor (canonical units). Over all 1,382 Bandai-Namco files, whose toe joints sit at the ball of
/// the foot, their median standing toe is 0.08–0.33 over the lowest point; on the Xia clips 0.16
/// and 0.22. On cmu-daz's DAZ skeleton, which has no toe joints, it is 0.3–3.9, and 1.6–2.4 on ten
/// of subject 08's eleven walks (9–13 cm): their standing feet rise along each walk, as on a
/// tilted floor (the standing toes lie about a tilted plane within 0.10–0.19 units, about a level
/// one within 0.39–0.54), and a foot's tip, the toe such a rig has, goes lower than a ball as the
/// heel lifts.
const LOWEST_UNDER_STANDING_TOES: f32 = 0.5;
/// Where the floor lies under the standing toes when the lowest point lies lower than that: their
/// median height over the lowest point over Bandai-Namco's files, the training set's floor.
const STANDING_TOE_CLEARANCE: f32 = 0.28;

/// The floor's height under `motion`, at the model rate. Corrected, it is the lowest heel or toe,
/// unless the toes are the feet's tips (a rig with no toe joint, [`CanonicalMotion::toe_tips`]) and
/// that lowest point lies more than [`LOWEST_UNDER_STANDING_TOES`] under the clip's standing toes:
/// then the floor is [`STANDING_TOE_CLEARANCE`] under them, as it is under the training set's. Rigs
/// with toe joints keep the lowest point, so every training set of them, and each model trained on
/// one, is as it was.
pub(crate) fn floor_height(motion: &CanonicalMotion, quirks: Quirks) -> f32 {
    let (p, frames) = (&motion.positions, motion.frames());
    match quirks {
        Quirks::Corrected => {
            let feet = layout::CONTACT_JOINTS;
            let lowest = (0..frames).flat_map(|f| feet.map(|j| p[f * JOINTS + j].y)).fold(f32::INFINITY, f32::min);
            match motion.toe_tips.then(|| standing_toe_height(p, frames)).flatten() {
                Some(toes) if toes - lowest > LOWEST_UNDER_STANDING_TOES => toes - STANDING_TOE_CLEARANCE,
                _ => lowest,
            }
        }
        Quirks::Original => {
            // Indices [4, 5] and [8, 9] meant for the 22-joint array, applied to the 21 body joints.
            let body = |f: usize, i: usize| p[f * JOINTS + 1 + i].y;
            let heights: Vec<f32> = (0..frames)
                .map(|f| [4, 5, 8, 9].map(|i| body(f, i)).into_iter().fold(f32::INFINITY, f32::min))
                .collect();
            let (lo, hi) = heights.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &h| (a.min(h), b.max(h)));
            // softmin(x, softness = 0.5) = min − log(0.5 + exp(min − max))
            (f64::from(lo) - (0.5 + f64::from(lo - hi).exp()).ln()) as f32
        }
    }
}

/// The median height of the toes of standing feet (the heel and the toe both slower than the
/// contact speed, whatever their height) over every frame, when at least
/// [`crate::retarget::MIN_FLAT_FEET`] feet stand.
fn standing_toe_height(p: &[Vec3], frames: usize) -> Option<f32> {
    let at = |f: usize, j: usize| p[f * JOINTS + j];
    let slow = |f: usize, j: usize| (at(f, j) - at(f - 1, j)).length_squared() < layout::CONTACT_SPEED2;
    let [left_heel, left_toe, right_heel, right_toe] = layout::CONTACT_JOINTS;
    let mut toes: Vec<f32> = (1..frames)
        .flat_map(|f| [(left_heel, left_toe), (right_heel, right_toe)].map(|foot| (f, foot)))
        .filter(|&(f, (heel, toe))| slow(f, heel) && slow(f, toe))
        .map(|(f, (_, toe))| at(f, toe).y)
        .collect();
    if toes.len() < crate::retarget::MIN_FLAT_FEET {
        return None;
    }
    let middle = toes.len() / 2;
    Some(*toes.select_nth_unstable_by(middle, f32::total_cmp).1)
}

/// `scipy.ndimage.gaussian_filter1d(x, sigma, mode='nearest')`: truncated at 4σ, edges repeated.
pub fn gaussian_filter(x: &[Vec3], sigma: f64) -> Vec<Vec3> {
    let radius = (4.0 * sigma + 0.5) as isize;
    let weights: Vec<f64> = (-radius..=radius).map(|k| (-0.5 * (k * k) as f64 / (sigma * sigma)).exp()).collect();
    let total: f64 = weights.iter().sum();
    let last = x.len() as isize - 1;
    (0..x.len() as isize)
        .map(|t| {
            let mut acc = glam::DVec3::ZERO;
            for (k, w) in (-radius..=radius).zip(&weights) {
                acc += x[(t + k).clamp(0, last) as usize].as_dvec3() * *w;
            }
            (acc / total).as_vec3()
        })
        .collect()
}

fn wrap_angle(a: f32) -> f32 {
    let a = f64::from(a);
    let two_pi = std::f64::consts::TAU;
    let w = a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor();
    w as f32
}

/// World-space joint positions of features, (frames, JOINTS): the root velocities integrated from the
/// identity (spec "Back to world space"), then `placement` applied, the toes' turn included. With `extend`, one more frame is
/// added after the last, restoring the frame that the features' look-ahead drops so that a clip keeps
/// its length: its root moved by the last root velocity, its pose extrapolated linearly from the last
/// two.
pub fn to_world(data: &[f32], placement: Placement, extend: bool) -> Vec<Vec3> {
    let frames = data.len() / CHANNELS;
    let mut frame_list: Vec<&[f32]> = data.chunks_exact(CHANNELS).collect();
    let extra: Vec<f32>;
    if extend && frames > 0 {
        let last = frame_list[frames - 1];
        let before = frame_list[frames.saturating_sub(2)];
        extra = (0..CHANNELS)
            .map(|c| if layout::POSITIONS.contains(&c) { 2.0 * last[c] - before[c] } else { last[c] })
            .collect();
        frame_list.push(&extra);
    }
    let mut out = Vec::with_capacity(frame_list.len() * JOINTS);
    let mut rotation = Quat::IDENTITY;
    let mut translation = Vec3::ZERO;
    let place = Quat::from_rotation_y(placement.heading);
    for frame in frame_list {
        for j in 0..JOINTS {
            let c = &frame[layout::joint(j)];
            let world = rotation * Vec3::new(c[0], 0.0, c[2]) + translation;
            let placed = place * world + placement.origin;
            out.push(Vec3::new(placed.x, c[1] + placement.floor, placed.z));
        }
        let v = &frame[layout::ROOT_VELOCITY];
        rotation = (Quat::from_rotation_y(-frame[layout::ROOT_YAW]) * rotation).normalize();
        translation += rotation * Vec3::new(v[0], 0.0, v[1]);
    }
    if placement.toe_turn != 0.0 {
        crate::retarget::turn_toes(&mut out, -placement.toe_turn);
    }
    if placement.shoulder_turn != Quat::IDENTITY {
        crate::retarget::turn_shoulders(&mut out, placement.shoulder_turn.inverse());
    }
    out
}
