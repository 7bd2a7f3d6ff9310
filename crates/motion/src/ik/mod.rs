//! Joint positions back onto a skeleton: inverse kinematics giving local rotations and the root
//! translation.
//!
//! The solver sweeps the skeleton parents first. Each joint is turned about its own position by the
//! rotation that best maps the nearest mapped joint down each of its branches onto its target (Wahba's
//! problem, solved with Horn's quaternion method). When the targets come from the same skeleton, one
//! sweep is exact wherever the joints between are mapped; a few more settle the unmapped ones between
//! (Bandai-Namco's shoulders, CMU's zero-length hip and spine joints). A joint of the arms with a
//! single mapped descendant gets the smallest turn that aligns it, so twist carries over from the
//! previous frame instead of jittering; elsewhere such a joint turns from the start's pose each
//! frame (`Solver::frame` says why). An upper arm or a thigh then turns about its bone to lay the
//! elbow's or knee's hinge, an axis fixed in its frame, across the plane its targets bend the limb
//! in (`hinge_twist`), so that its twist follows the hinge rather than drifting; a limb straight in
//! the first frame takes the hinge a body at rest bends it about (`Solver::rest_hinges`). Joints
//! above the hips and joints without rotation channels keep their rest rotation; every other joint
//! starts from the target file's first frame ([`Start`]), and keeps it where the targets leave it
//! open. A canonical joint played by an End Site (a toe at the end of the foot) is a point like a
//! joint's, and turns the joint that has it.

use std::borrow::Cow;

use glam::{DMat3, DQuat, DVec3, DVec4, Quat, Vec3};

use crate::canonical::{JOINTS, joint};
use crate::error::Result;
use crate::retarget::Binding;
use crate::skeleton::{Channel, Motion, Skeleton};

mod solver;

use solver::{Solver, Targets};

/// Sweeps over the skeleton for the first frame and for every later one (warm-started from the
/// previous frame).
#[derive(Clone, Copy, Debug)]
pub struct Sweeps {
    pub first: usize,
    pub later: usize,
}

impl Default for Sweeps {
    fn default() -> Self {
        Sweeps { first: 12, later: 4 }
    }
}

/// Where the solver starts, per joint of the target skeleton: local rotations and translations, as
/// the target file has them, for its first frame or for every frame. What the targets leave open
/// keeps them: the joints below the mapped ones (fingers, jaw, eyes, a prop), which would otherwise
/// take the rest pose whatever it is (a SOMA export's rest rotations live in its first frame, not
/// its offsets, so its fingers would point 20 cm off), the turn of a mapped joint that nothing
/// mapped hangs from (the head, played by a joint), and the translation of a joint below the root
/// that has position channels (Perception Neuron and SOMA key every bone's length; the rest offsets
/// are not those lengths).
///
/// Held for one frame, the solve keeps that frame's values throughout, and warm-starts what it turns
/// from the frame before. Held for every frame of a motion that the result is a changed copy of (a
/// reconstruction, an edit, a style transfer onto the clip's own rig), frame `f` of the solve takes
/// frame `f`'s values for what it leaves open, and starts from frame `f`'s pose what it turns, so
/// that the twist no canonical joint gives (of a forearm, a hand) is the file's own. Past its last
/// frame the last holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Start {
    /// Frame after frame, one per joint.
    pub rotations: Vec<Quat>,
    pub translations: Vec<Vec3>,
}

impl Start {
    /// The first frame of `motion`; none for a motion without frames.
    pub fn first_frame(motion: &Motion) -> Option<Start> {
        (motion.frames() > 0).then(|| Start {
            rotations: motion.local_rotations(0).to_vec(),
            translations: motion.local_translations(0).to_vec(),
        })
    }

    /// Every frame of `motion`; none for a motion without frames.
    pub fn every_frame(motion: &Motion) -> Option<Start> {
        (motion.frames() > 0)
            .then(|| Start { rotations: motion.rotations.clone(), translations: motion.translations.clone() })
    }

    /// How many frames it holds for a skeleton of `joints`; zero where it does not fit that skeleton.
    fn frames(&self, joints: usize) -> usize {
        let fits = joints > 0 && self.rotations.len() % joints == 0 && self.translations.len() == self.rotations.len();
        if fits { self.rotations.len() / joints } else { 0 }
    }

    /// Frame `f`'s rotations and translations, the last frame's past the end.
    fn frame(&self, f: usize, joints: usize) -> (&[Quat], &[Vec3]) {
        let f = f.min(self.frames(joints).saturating_sub(1));
        (&self.rotations[f * joints..(f + 1) * joints], &self.translations[f * joints..(f + 1) * joints])
    }
}

/// A motion on `skeleton` whose mapped joints follow `positions`, (frames, JOINTS) canonical joint
/// positions in canonical units, solved from `start` (the rest pose where there is none).
pub fn solve(
    positions: &[Vec3],
    frame_time: f64,
    skeleton: &Skeleton,
    binding: &Binding,
    start: Option<&Start>,
    sweeps: Sweeps,
) -> Result<Motion> {
    let moving = placeable(skeleton, binding);
    let skeleton: &Skeleton = &moving;
    let solver = Solver::new(skeleton, binding)?;
    let frames = positions.len() / JOINTS;
    let mut motion = Motion::rest(skeleton.clone(), frames, frame_time);
    let joints = skeleton.len();
    let mut rotations = vec![Quat::IDENTITY; joints];
    // The pose the joints that turn from the start ([`Solver::frame`]) turn from in every frame:
    // the start's latest frame, or the rest pose.
    let mut anchor = rotations.clone();
    // Per upper arm and thigh, its hinge's axis in its own frame ([`hinge_twist`]), once known.
    let mut axes = vec![None; joints];
    let mut translations: Vec<Vec3> = skeleton.joints.iter().map(|j| j.offset).collect();
    let start = start.filter(|s| s.frames(joints) > 0);
    let keyed = start.map_or(0, |s| s.frames(joints));
    let mut targets = Targets { joints: vec![None; joints], ends: vec![None; joints] };
    let down = binding.map.up.to_y_up().inverse();
    let turned = binding.map.up != crate::retarget::Up::PosY;
    for f in 0..frames {
        for c in 0..JOINTS {
            let p = positions[f * JOINTS + c] / binding.scale;
            let p = if turned { down * p } else { p };
            if let Some(i) = binding.indices[c] {
                targets.joints[i] = Some(p);
            } else if let Some(i) = binding.end_sites[c] {
                targets.ends[i] = Some(p);
            }
        }
        if let Some(start) = start.filter(|_| f < keyed) {
            solver.start_from(start.frame(f, joints), &mut translations, &mut rotations);
            anchor.copy_from_slice(&rotations);
            axes.fill(None);
        }
        if f == 0 && keyed <= 1 {
            solver.rest_hinges(&translations, &rotations, (down * Vec3::Y).as_dvec3(), &mut axes);
        }
        let count = if f == 0 { sweeps.first } else { sweeps.later };
        solver.frame(&targets, &anchor, &mut axes, &mut translations, &mut rotations, count);
        motion.translations[f * joints..(f + 1) * joints].copy_from_slice(&translations);
        motion.rotations[f * joints..(f + 1) * joints].copy_from_slice(&rotations);
    }
    Ok(motion)
}

/// The skeleton to solve on: as it is, or, where neither the hips nor the root has position
/// channels (a rig made for motion in place), with position channels given to the root so that the
/// character can travel. The joints, their names and offsets stay; BVH readers take a root with six
/// channels as the usual case.
fn placeable<'a>(skeleton: &'a Skeleton, binding: &Binding) -> Cow<'a, Skeleton> {
    let moves = |j: Option<usize>| j.and_then(|j| skeleton.joints.get(j)).is_none_or(|j| j.has_position());
    let hips = binding.indices[joint::HIPS];
    let root = hips.map(|h| root_of(skeleton, h));
    if moves(hips) || moves(root) {
        return Cow::Borrowed(skeleton);
    }
    let mut moving = skeleton.clone();
    let root = &mut moving.joints[root.unwrap_or(0)];
    root.channels.splice(0..0, [Channel::PositionX, Channel::PositionY, Channel::PositionZ]);
    Cow::Owned(moving)
}

/// The root of the hierarchy joint `j` is in (a file may hold a prop's beside the character's).
fn root_of(skeleton: &Skeleton, mut j: usize) -> usize {
    while let Some(p) = skeleton.joints[j].parent {
        j = p;
    }
    j
}

/// A point the map places: a joint, or the End Site of one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Point {
    Joint(usize),
    End(usize),
}

impl Point {
    /// The canonical joint the point plays in `binding`.
    pub(crate) fn canonical(self, binding: &Binding) -> Option<usize> {
        let (slots, i) = match self {
            Point::Joint(i) => (&binding.indices, i),
            Point::End(i) => (&binding.end_sites, i),
        };
        slots.iter().position(|&s| s == Some(i))
    }
}

/// Per joint of `skeleton`, the nearest points `binding` places down each of its branches: its own
/// End Site where the map places that, and the first mapped joint (or End Site) down each child.
/// Empty where nothing below the joint is placed.
pub(crate) fn nearest_points(skeleton: &Skeleton, binding: &Binding) -> Vec<Vec<Point>> {
    let mapped: Vec<bool> = (0..skeleton.len()).map(|i| binding.indices.contains(&Some(i))).collect();
    let mut nearest: Vec<Vec<Point>> = (0..skeleton.len())
        .map(|i| if binding.end_sites.contains(&Some(i)) { vec![Point::End(i)] } else { Vec::new() })
        .collect();
    // BVH lists each joint after its parent, so one sweep from the last joint settles them all.
    for i in (0..skeleton.len()).rev() {
        if let Some(p) = skeleton.joints[i].parent {
            let below = if mapped[i] { vec![Point::Joint(i)] } else { nearest[i].clone() };
            nearest[p].extend(below);
        }
    }
    nearest
}

/// The rotation R closest to the identity that minimises Σ |R·a − b|² over the pairs (a, b): Horn's
/// method, the dominant eigenvector of his 4×4 matrix, by power iteration from the identity.
pub fn best_rotation(pairs: impl Iterator<Item = (DVec3, DVec3)>) -> DQuat {
    let mut m = DMat3::ZERO;
    let mut bound = 0.0;
    for (a, b) in pairs {
        // m[i][j] = Σ a_i b_j
        m += DMat3::from_cols(a * b.x, a * b.y, a * b.z);
        bound += a.length() * b.length();
    }
    if bound < 1e-12 {
        return DQuat::IDENTITY;
    }
    let s = |i: usize, j: usize| m.col(j)[i];
    let (sxx, sxy, sxz, syx, syy, syz, szx, szy, szz) =
        (s(0, 0), s(0, 1), s(0, 2), s(1, 0), s(1, 1), s(1, 2), s(2, 0), s(2, 1), s(2, 2));
    // Horn's N (rows and columns in the order w, x, y, z), shifted by `bound` to make it positive.
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let apply = |v: DVec4| {
        DVec4::new(
            n[0][0] * v.x + n[0][1] * v.y + n[0][2] * v.z + n[0][3] * v.w + bound * v.x,
            n[1][0] * v.x + n[1][1] * v.y + n[1][2] * v.z + n[1][3] * v.w + bound * v.y,
            n[2][0] * v.x + n[2][1] * v.y + n[2][2] * v.z + n[2][3] * v.w + bound * v.z,
            n[3][0] * v.x + n[3][1] * v.y + n[3][2] * v.z + n[3][3] * v.w + bound * v.w,
        )
    };
    // v = (w, x, y, z)
    let mut v = DVec4::new(1.0, 0.0, 0.0, 0.0);
    for _ in 0..64 {
        let next = apply(v).normalize();
        let done = (next - v).length_squared() < 1e-26;
        v = next;
        if done {
            break;
        }
    }
    DQuat::from_xyzw(v.y, v.z, v.w, v.x).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horn_recovers_a_known_rotation() {
        let r = DQuat::from_euler(glam::EulerRot::ZXY, 0.4, -0.9, 1.3);
        let points = [DVec3::X, DVec3::new(0.0, 2.0, 0.5), DVec3::new(-1.0, 0.3, 3.0)];
        let q = best_rotation(points.iter().map(|&a| (a, r * a)));
        assert!(q.dot(r).abs() > 1.0 - 1e-9, "{q} vs {r}");
    }

    #[test]
    fn one_pair_gives_the_smallest_turn() {
        let q = best_rotation([(DVec3::X, DVec3::Y * 2.0)].into_iter());
        let expect = DQuat::from_rotation_arc(DVec3::X, DVec3::Y);
        assert!(q.dot(expect).abs() > 1.0 - 1e-9, "{q}");
    }
}
