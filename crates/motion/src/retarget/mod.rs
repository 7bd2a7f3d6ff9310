//! Joint maps and retargeting onto the canonical skeleton.
//!
//! A [`JointMap`] names, for each canonical joint, the source joint that plays it. Retargeting runs
//! forward kinematics on the source, keeps the mapped joints in canonical order, derives the ones the
//! source lacks, and scales everything so that the source's leg length (thigh plus shin) equals the
//! canonical one. That makes cm, inch and metre files alike.

mod augment;
mod binding;
mod body;
mod map;
mod shape;

pub use augment::*;
pub use binding::*;
pub use body::*;
pub use map::*;
pub use shape::*;

use glam::{Quat, Vec3};

use crate::canonical::{self, JOINTS, joint};
use crate::skeleton::{Motion, Skeleton};

/// The source motion's canonical joint positions.
pub fn to_canonical(motion: &Motion, binding: &Binding) -> CanonicalMotion {
    let positions = canonical_positions(motion, binding);
    let rest_foot_pitch = rest_foot_pitch(&motion.skeleton, binding);
    let toe_tips = [joint::LEFT_TOE, joint::RIGHT_TOE].iter().any(|&toe| binding.indices[toe].is_none());
    CanonicalMotion {
        positions,
        frame_time: motion.frame_time,
        toe_turn: 0.0,
        rest_foot_pitch,
        toe_tips,
        shoulder_turn: Quat::IDENTITY,
    }
}

/// Every frame's canonical joint positions, (frames, JOINTS).
fn canonical_positions(motion: &Motion, binding: &Binding) -> Vec<Vec3> {
    let up = binding.map.up.to_y_up();
    let mut positions: Vec<Vec3> = binding
        .mapped_points(motion)
        .into_iter()
        .map(|p| {
            let at = p.unwrap_or(Vec3::ZERO) * binding.scale;
            if binding.map.up == Up::PosY { at } else { up * at }
        })
        .collect();
    for frame in positions.chunks_mut(JOINTS) {
        derive_missing(frame, binding);
    }
    positions
}

/// The feet's pitch in the rig's rest pose (radians below the horizontal from the ankle to the toe,
/// the two sides' mean) when that pose stands: both shins within 30° of straight down. A rest pose
/// that says nothing of the legs gives `None` (Bandai-Namco's lays every bone along one axis).
fn rest_foot_pitch(skeleton: &Skeleton, binding: &Binding) -> Option<f32> {
    let rest = canonical_positions(&Motion::rest(skeleton.clone(), 1, 1.0), binding);
    let mut sum = 0.0;
    for (knee, ankle, toe) in LEGS {
        let (shin, foot) = (rest[ankle] - rest[knee], rest[toe] - rest[ankle]);
        if shin.try_normalize()?.y > -(30f32.to_radians().cos()) || foot.length() == 0.0 {
            return None;
        }
        sum += canonical::pitch(foot);
    }
    Some(0.5 * sum)
}

/// Each leg's knee, ankle and toe.
const LEGS: [(usize, usize, usize); 2] =
    [(joint::LEFT_LEG, joint::LEFT_FOOT, joint::LEFT_TOE), (joint::RIGHT_LEG, joint::RIGHT_FOOT, joint::RIGHT_TOE)];

fn derive_missing(frame: &mut [Vec3], binding: &Binding) {
    let (neck, head, chest) = (joint::NECK, joint::NECK + 1, joint::SPINE + 1);
    let unplaced = |j: usize| binding.map.sources[j - 1] == Source::Extend && binding.end_sites[j].is_none();
    if unplaced(neck) && unplaced(head) {
        // Neither is in the file, and the chest does not turn: the head on along the spine.
        let below = if (frame[chest] - frame[joint::SPINE]).length() > 1e-6 { joint::SPINE } else { joint::HIPS };
        let along = (frame[chest] - frame[below]).normalize_or(Vec3::Y);
        frame[head] = frame[chest] + along * (canonical::bone_length(neck) + canonical::bone_length(head));
    }
    for (j, source) in binding.map.sources.iter().enumerate() {
        let j = j + 1;
        if *source != Source::Extend || binding.end_sites[j].is_some() || (j == head && unplaced(neck)) {
            continue;
        }
        let parent = canonical::PARENTS[j].unwrap_or(0);
        if j == joint::NECK {
            // Between the chest and the head, as far along as the canonical neck is.
            let (neck, head) = (canonical::bone_length(joint::NECK), canonical::bone_length(joint::NECK + 1));
            let along = neck / (neck + head).max(1e-6);
            frame[j] = frame[parent].lerp(frame[joint::NECK + 1], along);
        } else if j == joint::LEFT_TOE || j == joint::RIGHT_TOE {
            // The canonical foot, forward of and below the ankle, facing where the hips face: the
            // left thigh to the right one, across the up axis. Where the foot joint turns, the
            // binding placed the toe in its frame instead; here nothing in the file says where the
            // foot points, so it stays flat and straight.
            let across = frame[joint::LEFT_UP_LEG] - frame[joint::RIGHT_UP_LEG];
            let forward = Vec3::new(across.x, 0.0, across.z).cross(Vec3::Y).normalize_or(Vec3::Z);
            let foot = Vec3::from(canonical::OFFSETS[j]);
            frame[j] = frame[parent] + forward * foot.x.hypot(foot.z) + Vec3::Y * foot.y;
        } else {
            // Along the bone above the parent: forearm→hand for the index, chest→neck for the head.
            let grand = canonical::PARENTS[parent].unwrap_or(0);
            let direction = (frame[parent] - frame[grand]).normalize_or(Vec3::X);
            frame[j] = frame[parent] + direction * canonical::bone_length(j);
        }
    }
}

/// How [`Source::Extend`] derives canonical joint `j`, for a reader.
pub fn derived_how(j: usize) -> &'static str {
    match j {
        joint::NECK => "between the chest and the head",
        joint::LEFT_TOE | joint::RIGHT_TOE => {
            "the canonical foot from the ankle, facing where the hips face with the foot down, turning with the foot"
        }
        j if j == joint::NECK + 1 => {
            "the neck, extended by the canonical bone; where the neck is derived too, the chest, on along the spine by the canonical neck and head, turning with the chest"
        }
        _ => "the hand, extended by the canonical bone",
    }
}
