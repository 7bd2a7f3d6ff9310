//! The solver: per frame, the skeleton swept parents first, each free joint turned onto its targets
//! (Wahba's problem), the upper arms and thighs twisted to lay their hinges, warm-started from the
//! frame before.

use glam::{DQuat, DVec3, Quat, Vec3};

use crate::canonical::{JOINTS, joint};
use crate::error::{Error, Result};
use crate::retarget::Binding;
use crate::skeleton::{Pose, Skeleton, forward_kinematics};

use super::{Point, best_rotation, nearest_points, root_of};

/// An upper arm's or a thigh's hinge: the elbow and wrist (knee and ankle) whose plane sets its
/// twist, and which way the limb bends from the body at rest: an elbow forward, a knee back.
#[derive(Clone, Copy, Debug)]
struct Hinge {
    elbow: usize,
    wrist: usize,
    forward: bool,
}

/// Per joint of the skeleton, where the map wants it and where it wants the joint's End Site.
pub(super) struct Targets {
    pub(super) joints: Vec<Option<Vec3>>,
    pub(super) ends: Vec<Option<Vec3>>,
}

pub(super) struct Solver<'a> {
    skeleton: &'a Skeleton,
    /// The joint whose translation places the character.
    placed: usize,
    hips: usize,
    /// Per joint, the nearest mapped point down each branch: its own End Site where the map places
    /// that, and the first mapped joint (or End Site) down each child.
    descendants: Vec<Vec<Point>>,
    /// Joints the solver turns, parents first.
    free: Vec<usize>,
    /// Per joint whose End Site the map places, where that End Site is in the joint's frame: the
    /// file's, or the point the binding derives in its place ([`Binding::site`]).
    sites: Vec<Option<Vec3>>,
    /// Per joint, whether it turns from the anchor pose each frame ([`Solver::frame`]).
    anchored: Vec<bool>,
    /// Per upper arm and thigh, its hinge ([`hinge_twist`]).
    hinges: Vec<Option<Hinge>>,
    /// Per canonical joint, the joint that plays it, as the binding has them.
    indices: [Option<usize>; JOINTS],
}

impl<'a> Solver<'a> {
    pub(super) fn new(skeleton: &'a Skeleton, binding: &Binding) -> Result<Solver<'a>> {
        let unusable = |problem: String| Error::Unusable {
            path: format!("the target skeleton (root `{}`)", skeleton.joints.first().map_or("?", |j| j.name.as_str()))
                .into(),
            problem,
        };
        let hips = binding.indices[joint::HIPS].ok_or_else(|| unusable("the joint map has no hips".into()))?;
        let root = root_of(skeleton, hips);
        let placed = if skeleton.joints[hips].has_position() { hips } else { root };
        if !skeleton.joints[placed].has_position() {
            return Err(unusable(format!(
                "neither the hips `{}` nor the root `{}` has position channels, so the character cannot move",
                skeleton.joints[hips].name, skeleton.joints[root].name
            )));
        }
        let descendants = nearest_points(skeleton, binding);
        let mut sites = vec![None; skeleton.len()];
        for (c, i) in binding.end_sites.iter().enumerate() {
            if let Some(i) = *i {
                sites[i] = binding.site(c, skeleton);
            }
        }
        // The canonical joint each point plays, to tell the arms'.
        let on_arm = |point: Point| point.canonical(binding).is_some_and(|c| c >= joint::LEFT_ARM);
        let anchored = (0..skeleton.len())
            .map(|j| match descendants[j][..] {
                [Point::End(d)] if d == j => true,
                [point] => !on_arm(point),
                _ => false,
            })
            .collect();
        let mut hinges = vec![None; skeleton.len()];
        for upper in [joint::LEFT_ARM, joint::RIGHT_ARM, joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG] {
            let (Some(j), Some(elbow), Some(wrist)) =
                (binding.indices[upper], binding.indices[upper + 1], binding.indices[upper + 2])
            else {
                continue;
            };
            if matches!(descendants[j][..], [Point::Joint(d)] if d == elbow) {
                let forward = upper == joint::LEFT_ARM || upper == joint::RIGHT_ARM;
                hinges[j] = Some(Hinge { elbow, wrist, forward });
            }
        }
        let indices = binding.indices;
        let mut solver =
            Solver { skeleton, placed, hips, descendants, free: Vec::new(), sites, anchored, hinges, indices };
        solver.free = (0..skeleton.len())
            .filter(|&i| {
                !solver.descendants[i].is_empty()
                    && skeleton.joints[i].rotation_order().count() == 3
                    && !solver.above_hips(i)
            })
            .collect();
        Ok(solver)
    }

    /// Takes one frame of a [`Start`]: every joint's rotation and (but for the placed joint's)
    /// translation, where its channels key them; the joints above the hips stay at rest.
    pub(super) fn start_from(
        &self,
        (from_rotations, from_translations): (&[Quat], &[Vec3]),
        translations: &mut [Vec3],
        rotations: &mut [Quat],
    ) {
        for (j, joint) in self.skeleton.joints.iter().enumerate() {
            if self.above_hips(j) {
                continue;
            }
            if joint.rotation_order().count() == 3 {
                rotations[j] = from_rotations[j];
            }
            if j != self.placed && joint.has_position() {
                translations[j] = from_translations[j];
            }
        }
    }

    /// The hinge's axis of each upper arm and thigh that stands straight in the pose of
    /// `translations` and `rotations` (the start's first frame), where its plane says nothing: the
    /// axis a body at rest bends it about, across the bone, the elbow toward the front and the knee
    /// toward the back (toward `up`, and down, for a bone along the front). The front is across the
    /// hips and the shoulders, as the features take it. A limb that stands bent keeps its own
    /// ([`Solver::frame`]). Taken instead where the arm first bent, from the twist it had drifted
    /// to by then, the hinge put a wave's upper arms, straight over the head from its second frame,
    /// back 74.8° off the capture's (14.2° so); the knees of cmu-daz's T-poses, 3.0° with their
    /// shins (2.3°).
    pub(super) fn rest_hinges(&self, translations: &[Vec3], rotations: &[Quat], up: DVec3, axes: &mut [Option<DVec3>]) {
        let mut pose = Pose::default();
        forward_kinematics(self.skeleton, translations, rotations, &mut pose);
        let at = |c: usize| self.indices[c].map(|i| pose.positions[i].as_dvec3());
        let across = |l: usize, r: usize| at(l).zip(at(r)).map_or(DVec3::ZERO, |(l, r)| l - r);
        let across = across(joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG) + across(joint::LEFT_ARM, joint::RIGHT_ARM);
        let Some(front) = across.cross(up).try_normalize() else { return };
        for (j, hinge) in self.hinges.iter().enumerate() {
            let Some(Hinge { elbow, wrist, forward }) = *hinge else { continue };
            let origin = pose.positions[j].as_dvec3();
            let bone = pose.positions[elbow].as_dvec3() - origin;
            let fore = (pose.positions[wrist] - pose.positions[elbow]).as_dvec3();
            if bend_sine(bone, fore) >= LOCK_SINE {
                continue;
            }
            let sign = if forward { 1.0 } else { -1.0 };
            let toward = if bone.cross(front).length() > 0.5 * bone.length() { front } else { up };
            if let Some(axis) = bone.cross(toward * sign).try_normalize() {
                axes[j] = Some(pose.rotations[j].as_dquat().inverse() * axis);
            }
        }
    }

    /// Whether joint `i` is an ancestor of the hips.
    fn above_hips(&self, i: usize) -> bool {
        let mut j = self.hips;
        while let Some(p) = self.skeleton.joints[j].parent {
            if p == i {
                return true;
            }
            j = p;
        }
        false
    }

    /// Solves one frame from `rotations` and `translations` (the frame before, or the start's).
    /// One placed point says nothing of a joint's twist about the bone to it, and turned from the
    /// frame before, the least turn each frame adds up over a clip to a twist that drifts (18° on
    /// average on a walk's bare feet). So a joint with one point turns from `anchor` instead, where
    /// its twist is the start's: a joint whose point is its own End Site (a head, a foot whose toe
    /// is an End Site or derived), and the legs, spine and neck, whose bones stay within a cone
    /// about the start's. A thigh turned so keeps the knee's hinge where the start has it. The least
    /// turn from the start flips where a target nears the opposite of the start's direction
    /// ([`from_anchor`] hands over to the frame before there). An arm ranges over the whole sphere
    /// about the shoulder, and turned from the start it did better on some clips and worse on
    /// others, so the arms carry their twist over from the frame before. An upper arm and a thigh
    /// then take the twist that bends the limb's hinge in its targets' plane ([`hinge_twist`]).
    pub(super) fn frame(
        &self,
        targets: &Targets,
        anchor: &[Quat],
        axes: &mut [Option<DVec3>],
        translations: &mut [Vec3],
        rotations: &mut [Quat],
        sweeps: usize,
    ) {
        let mut pose = Pose::default();
        // Place the character: the placed joint's parents are fixed, so one correction is exact.
        forward_kinematics(self.skeleton, translations, rotations, &mut pose);
        if let Some(target) = targets.joints[self.hips] {
            let error = target - pose.positions[self.hips];
            let parent = self.skeleton.joints[self.placed].parent.map_or(Quat::IDENTITY, |p| pose.rotations[p]);
            translations[self.placed] += parent.inverse() * error;
        }
        for _ in 0..sweeps {
            for &j in &self.free {
                forward_kinematics(self.skeleton, translations, rotations, &mut pose);
                let origin = pose.positions[j].as_dvec3();
                let mut pairs = self.descendants[j].iter().filter_map(|&point| {
                    let (at, target) = match point {
                        Point::Joint(d) => (pose.positions[d], targets.joints[d]?),
                        Point::End(d) => {
                            let end = self.sites[d]?;
                            (pose.positions[d] + pose.rotations[d] * end, targets.ends[d]?)
                        }
                    };
                    Some((at.as_dvec3() - origin, target.as_dvec3() - origin))
                });
                let parent = self.skeleton.joints[j].parent.map_or(DQuat::IDENTITY, |p| pose.rotations[p].as_dquat());
                let now = pose.rotations[j].as_dquat();
                // An anchored joint has one point; the others take every pair, with no Vec per joint.
                let global = match (self.anchored[j], self.anchored[j].then(|| pairs.next()).flatten()) {
                    (true, Some((at, target))) => from_anchor(now, parent * anchor[j].as_dquat(), at, target),
                    (true, None) => now,
                    (false, _) => best_rotation(pairs) * now,
                };
                let global = match self.hinges[j] {
                    Some(Hinge { elbow, wrist, .. }) => {
                        // The hinge's axis, from the pose as it stands where it is bent: the start's,
                        // or else the first frame's solved so.
                        let bone = pose.positions[elbow].as_dvec3() - origin;
                        let fore = (pose.positions[wrist] - pose.positions[elbow]).as_dvec3();
                        if axes[j].is_none() && bend_sine(bone, fore) >= LOCK_SINE {
                            axes[j] = Some(now.inverse() * bone.cross(fore).normalize());
                        }
                        match (axes[j], targets.joints[elbow], targets.joints[wrist]) {
                            (Some(axis), Some(te), Some(tw)) => {
                                hinge_twist(global * axis, te.as_dvec3() - origin, tw.as_dvec3() - origin) * global
                            }
                            _ => global,
                        }
                    }
                    None => global,
                };
                rotations[j] = (parent.inverse() * global).normalize().as_quat();
            }
        }
    }
}

/// The global rotation of a joint with one point that turns from the start (`from`: its start's
/// local rotation under its parent's rotation now), at `now` with the point `at` and its `target`
/// (both from the joint). Where the target lies within 90° of where the start puts the point, the
/// least turn onto it from the start; past 150°, where that turn nears a half turn about an axis the
/// target no longer settles and flips from frame to frame, the least turn from `now` (the frame
/// before), as the arms always take; a smooth blend between. On cmu-daz's `09_10`, whose capture
/// spins a shin half a turn about itself in frames 25–40, the foot below it jumped 171° in one frame
/// without the blend, and 94° with it, as when it always turned from the frame before.
fn from_anchor(now: DQuat, from: DQuat, at: DVec3, target: DVec3) -> DQuat {
    let started = from * (now.inverse() * at);
    // A bone or target of no length has no direction: the start's pose, as for any turn.
    let degrees = started.angle_between(target).to_degrees();
    let x = if degrees.is_finite() { ((150.0 - degrees) / 60.0).clamp(0.0, 1.0) } else { 1.0 };
    let weight = x * x * (3.0 - 2.0 * x);
    let carried = best_rotation(std::iter::once((at, target))) * now;
    carried.slerp(best_rotation(std::iter::once((started, target))) * from, weight)
}

/// The sine of the angle a limb bends by at its hinge, from the bone to it and the bone after.
fn bend_sine(bone: DVec3, fore: DVec3) -> f64 {
    bone.cross(fore).length() / (bone.length() * fore.length()).max(1e-12)
}

/// Bent this far (10°), a limb says where its hinge's axis is. Nearer straight, where a real
/// capture's knee is in a T-pose, the plane is more the capture's noise than the hinge: locked from
/// 5° of bend, cmu-daz's thighs came back 5.4° off the capture's, against 2.6° from 10°.
const LOCK_SINE: f64 = 0.17;

/// The turn about an upper arm's bone that lays the elbow's hinge across the plane the targets bend
/// the arm in: with the hinge's axis at `hinge` as the arm stands (the bone already swung onto the
/// elbow's target), and the targets of the elbow and the wrist, `to_elbow` and `to_wrist`, from the
/// shoulder; the same for a thigh, its knee and ankle. The axis is fixed in the upper arm's frame,
/// as a hinge's is: the start's pose's where that stands bent, a body at rest's where it stands
/// straight ([`Solver::rest_hinges`]), else taken where the limb first stands bent.
///
/// One point says nothing of the bone's twist: the upper arm's, carried from the frame before,
/// drifted (32° off the capture's on cmu-daz put back from the first frame; 9.6° with this turn),
/// and the thigh's, turned from the start, was 6.1° off (2.6°). The wrist and the ankle say it.
/// Where the targets are near straight their plane says nothing, and the turn fades out (bent under
/// 6°: none; over 17°: all of it); the axis, kept, turns the twist back when they bend again.
fn hinge_twist(hinge: DVec3, to_elbow: DVec3, to_wrist: DVec3) -> DQuat {
    let Some(axis) = to_elbow.try_normalize() else { return DQuat::IDENTITY };
    let across = |n: DVec3| (n - axis * n.dot(axis)).try_normalize();
    let fore = to_wrist - to_elbow;
    let (Some(now), Some(want)) = (across(hinge), across(to_elbow.cross(fore))) else { return DQuat::IDENTITY };
    let x = ((bend_sine(to_elbow, fore) - 0.1) / 0.2).clamp(0.0, 1.0);
    let angle = axis.dot(now.cross(want)).atan2(now.dot(want));
    DQuat::from_axis_angle(axis, angle * x * x * (3.0 - 2.0 * x))
}
