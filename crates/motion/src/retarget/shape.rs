//! The shapes a body is put in: the feet's pitch, the shoulders on the chest, and the torso's
//! frame.

use glam::{Mat3, Quat, Vec3};

use super::LEGS;
use crate::canonical::{self, JOINTS, joint};

/// Flat feet (one foot in one frame) that [`CanonicalMotion::flat_foot_pitch`](super::CanonicalMotion::flat_foot_pitch) needs.
pub const MIN_FLAT_FEET: usize = 10;

/// How much more a foot that the contact rule counts as flat is pitched than the rig's foot at
/// rest: 3.5° on the CMU rig (the two Xia clips' mean against its rest pose) and 4.8° on the DAZ
/// rig (the median of 32 cmu-daz clips), the two rigs here whose rest poses stand. Some of a
/// planted foot's frames are the heel lifting, and a walker's weight is over the ball.
pub const FLAT_FOOT_LIFT: f32 = 4.0 * std::f32::consts::PI / 180.0;

/// Each frame's toes, in (frames, JOINTS) positions, turned by `angle` radians about their ankles in
/// the plane of knee, ankle and toe: a positive angle opens the foot away from the shin, raising
/// the toe of a foot that stands on the floor. Turning by the opposite angle undoes it. A foot in
/// line with its shin, which has no such plane, is left as it is.
pub fn turn_toes(positions: &mut [Vec3], angle: f32) {
    for frame in positions.chunks_exact_mut(JOINTS) {
        for (knee, ankle, toe) in LEGS {
            let (shin, foot) = (frame[ankle] - frame[knee], frame[toe] - frame[ankle]);
            let axis = shin.cross(foot);
            // Under a thousandth of a radian from the shin's line, the plane is noise.
            if axis.length() > 1e-3 * shin.length() * foot.length() {
                frame[toe] = frame[ankle] + Quat::from_axis_angle(axis.normalize(), angle) * foot;
            }
        }
    }
}

/// Which frames [`CanonicalMotion::hanging_shoulders`](super::CanonicalMotion::hanging_shoulders) counts as the arms hanging, and how many it
/// needs to say where a clip hangs its shoulders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hanging {
    /// How near the chest's down both upper arms must point, in radians.
    pub angle: f32,
    /// Frames with both arms hanging that a clip needs.
    pub frames: usize,
}

impl Hanging {
    /// The features' rule: within 45° of the chest's down, for half a second at the model rate.
    /// Within 5° of it, other rules move the arms of Bandai-Namco's and cmu-daz's clips by under
    /// 0.05 cm on average, and the Xia clips' old man's by up to 0.54 cm
    /// (`cargo test --test mocap -- --ignored measure_hanging_rules --nocapture`).
    pub const RULE: Hanging = Hanging { angle: 45.0 * std::f32::consts::PI / 180.0, frames: 30 };
}

/// The chest's frame in a pose: its columns point left (the right shoulder to the left), up (Spine1
/// to Neck1, made square to it) and forward.
pub fn chest(frame: &[Vec3]) -> Mat3 {
    let left = (frame[joint::LEFT_ARM] - frame[joint::RIGHT_ARM]).normalize_or(Vec3::X);
    let rise = frame[joint::NECK] - frame[joint::SPINE1];
    let up = (rise - left * rise.dot(left)).normalize_or(left.any_orthonormal_vector());
    Mat3::from_cols(left, up, left.cross(up))
}

/// The two shoulders' mean place from Neck1 in `chest`, the right one mirrored: half their
/// spread across, and how far both lie under and in front of Neck1 (the frame makes those two the
/// same on both sides).
pub(super) fn shoulders_in(frame: &[Vec3], chest: Mat3) -> Vec3 {
    let to = |arm: usize| chest.transpose() * (frame[arm] - frame[joint::NECK]);
    let (left, right) = (to(joint::LEFT_ARM), to(joint::RIGHT_ARM));
    Vec3::new(0.5 * (left.x - right.x), 0.5 * (left.y + right.y), 0.5 * (left.z + right.z))
}

/// The direction from Neck1 to the shoulders, as [`CanonicalMotion::hanging_shoulders`](super::CanonicalMotion::hanging_shoulders) measures a
/// clip's, in the canonical body: 20.5° below the line across, the mean of three rigs' hanging arms
/// (Bandai-Namco's 20.2°, over 54 clips of every style; cmu-daz's DAZ rig's 22.3°; the Xia clips'
/// neutral walk on the CMU rig, 19.0°). The canonical skeleton's own rest is a T-pose, whose
/// shoulders sit higher (8.8°) than any capture's with the arms down; CMU subject 16 hangs them at
/// 10.8° and the Xia clips' old man at 4.6°.
pub fn canonical_shoulders() -> Vec3 {
    Vec3::new(0.924, -0.350, -0.153).normalize()
}

/// Turns both shoulders about Neck1 by `turn` in each frame's chest ([`chest`]), the right one by its
/// mirror image: the two shoulders' mean place (`shoulders_in`) turns, and each arm moves with its
/// shoulder. The line between the shoulders keeps its direction, so the chest's frame is the same
/// after, and the inverse turn undoes it.
pub fn turn_shoulders(positions: &mut [Vec3], turn: Quat) {
    let mirror = Vec3::new(-1.0, 1.0, 1.0);
    for frame in positions.chunks_exact_mut(JOINTS) {
        let chest = chest(frame);
        let mean = shoulders_in(frame, chest);
        let change = turn * mean - mean;
        let (left, right) = (chest * change, chest * (change * mirror));
        for j in ARMS {
            frame[j] += if j < joint::RIGHT_ARM { left } else { right };
        }
    }
}

/// The canonical ancestors of joint `j`, nearest first.
pub(super) fn ancestors(j: usize) -> impl Iterator<Item = usize> {
    std::iter::successors(canonical::PARENTS[j], |&p| canonical::PARENTS[p])
}

/// The arm joints, shoulders to finger tips, each after its parent.
pub const ARMS: std::ops::RangeInclusive<usize> = joint::LEFT_ARM..=joint::RIGHT_HAND_INDEX;

/// The torso's frame in a pose: its columns point left across the hips (right thigh to left, made
/// square to the spine), up the spine (Spine to Neck1) and forward.
pub fn torso(frame: &[Vec3]) -> Mat3 {
    let up = (frame[joint::NECK] - frame[joint::SPINE]).normalize_or(Vec3::Y);
    let across = frame[joint::LEFT_UP_LEG] - frame[joint::RIGHT_UP_LEG];
    let left = (across - up * across.dot(up)).normalize_or(up.any_orthonormal_vector());
    Mat3::from_cols(left, up, left.cross(up))
}
