//! A joint map resolved on one skeleton: joint indices, the unit, the up axis, and what the
//! derived joints are placed from.

use std::path::Path;

use glam::Vec3;

use super::map::{JointMap, Source};
use crate::automap::Found;
use crate::canonical::{self, JOINTS, NAMES, joint};
use crate::error::{Error, Result};
use crate::skeleton::{Motion, Pose, Skeleton, forward_kinematics};

/// A joint map resolved on one skeleton.
#[derive(Clone, Debug)]
pub struct Binding {
    pub map: JointMap,
    /// Source joint index per canonical joint (`None` for the reference and derived joints).
    pub indices: [Option<usize>; JOINTS],
    /// Per canonical joint played by an End Site, or by a point derived in its place
    /// (`derived_sites`), the source joint that has it.
    pub end_sites: [Option<usize>; JOINTS],
    /// Per canonical joint played by a point the binding places on a source joint, in place of an
    /// End Site the file does not have, where that point is in the joint's own frame: the toe of a
    /// bare foot (`Binding::turn_bare_toes_with_their_feet`), the head of a rig that ends at the chest
    /// (`Binding::set_a_bare_head_on_the_chest`). `end_sites` names the joint.
    pub derived_sites: [Option<Vec3>; JOINTS],
    /// Canonical units per source unit.
    pub scale: f32,
    /// How the map was found, when `--skeleton auto` found it from the rig itself.
    pub found: Option<Box<Found>>,
}

impl Binding {
    /// Centimetres per canonical unit for motion from this source.
    pub fn cm_per_unit(&self) -> f64 {
        self.map.unit_cm / f64::from(self.scale)
    }

    /// Where a motion on the bound skeleton puts each canonical joint the map places, joints and
    /// End Sites alike (and a derived toe placed in its foot's frame), in the motion's own units and
    /// axes: (frames, JOINTS), `None` for the other joints the map derives or leaves out. What a round trip back onto the skeleton is measured on.
    pub fn mapped_points(&self, motion: &Motion) -> Vec<Option<Vec3>> {
        let mut pose = Pose::default();
        let mut out = Vec::with_capacity(motion.frames() * JOINTS);
        for f in 0..motion.frames() {
            forward_kinematics(&motion.skeleton, motion.local_translations(f), motion.local_rotations(f), &mut pose);
            out.extend((0..JOINTS).map(|c| self.point(c, &motion.skeleton, &pose)));
        }
        out
    }

    /// Where `pose` of the bound skeleton puts canonical joint `c`, if the map places it: the joint
    /// that plays it, or the End Site (or the point derived in its place) of the joint that has it.
    pub fn point(&self, c: usize, skeleton: &Skeleton, pose: &Pose) -> Option<Vec3> {
        match (self.indices[c], self.end_sites[c]) {
            (Some(i), _) => Some(pose.positions[i]),
            (None, Some(i)) => self.site(c, skeleton).map(|end| pose.positions[i] + pose.rotations[i] * end),
            (None, None) => None,
        }
    }

    /// Where canonical joint `c`'s End Site (or the point derived in its place) is, in the frame of
    /// the joint that has it.
    pub fn site(&self, c: usize, skeleton: &Skeleton) -> Option<Vec3> {
        self.derived_sites[c].or_else(|| skeleton.joints.get(self.end_sites[c]?)?.end_site)
    }

    /// Places each toe the map derives below a foot joint with three rotation channels in that
    /// foot's frame, so that the toe pitches and turns with the foot, on the way in and by IK on
    /// the way out. The place is the derived flat foot (the canonical foot from the ankle, facing
    /// where the hips face) as the foot's frame sees it on average over the frames where the ankle
    /// moves least, which are the frames the foot is down and flat. A foot that turns so much over
    /// those frames that no one place in its frame stands for them (their mean under half the
    /// foot's length), or a motion whose hips face nowhere, keeps the flat foot of every frame.
    fn turn_bare_toes_with_their_feet(&mut self, motion: &Motion) {
        let up = self.map.up.to_y_up().inverse() * Vec3::Y;
        let (Some(left), Some(right)) = (self.indices[joint::LEFT_UP_LEG], self.indices[joint::RIGHT_UP_LEG]) else {
            return;
        };
        for (foot, toe) in [(joint::LEFT_FOOT, joint::LEFT_TOE), (joint::RIGHT_FOOT, joint::RIGHT_TOE)] {
            let Some(ankle) = self.indices[foot] else { continue };
            if self.map.sources[toe - 1] != Source::Extend
                || motion.skeleton.joints[ankle].rotation_order().count() != 3
            {
                continue;
            }
            let canonical = Vec3::from(canonical::OFFSETS[toe]);
            let (along, below) = (canonical.x.hypot(canonical.z) / self.scale, canonical.y / self.scale);
            // Per frame, the ankle and, in the foot's frame, the flat foot.
            let mut pose = Pose::default();
            let mut frames: Vec<(Vec3, Vec3)> = Vec::with_capacity(motion.frames());
            for f in 0..motion.frames() {
                forward_kinematics(
                    &motion.skeleton,
                    motion.local_translations(f),
                    motion.local_rotations(f),
                    &mut pose,
                );
                let across = pose.positions[left] - pose.positions[right];
                let Some(forward) = (across - up * across.dot(up)).cross(up).try_normalize() else { continue };
                let flat = forward * along + up * below;
                frames.push((pose.positions[ankle], pose.rotations[ankle].inverse() * flat));
            }
            if frames.is_empty() {
                continue;
            }
            let speed = |k: usize| (frames[(k + 1).min(frames.len() - 1)].0 - frames[k.saturating_sub(1)].0).length();
            let speeds: Vec<f32> = (0..frames.len()).map(speed).collect();
            let mut sorted = speeds.clone();
            let median = *sorted.select_nth_unstable_by((frames.len() - 1) / 2, f32::total_cmp).1;
            let down: Vec<Vec3> =
                frames.iter().zip(&speeds).filter(|&(_, &s)| s <= median).map(|(&(_, local), _)| local).collect();
            let mean = down.iter().sum::<Vec3>() / down.len() as f32;
            let length = along.hypot(below);
            if length > 0.0 && mean.is_finite() && mean.length() >= 0.5 * length {
                self.derived_sites[toe] = Some(mean.normalize() * length);
                self.end_sites[toe] = Some(ankle);
            }
        }
    }

    /// Places the head of a map that derives both the neck and the head (a rig whose spine ends
    /// where the arms leave it) in the chest's frame, so that the head leans and turns with the
    /// chest on the way in, and IK turns the chest to reach it on the way out. The place is on along
    /// the spine, from the joint below the chest through the chest, by the canonical neck and head,
    /// as the chest's frame sees that line on average over the motion. A chest without rotation
    /// channels, or one that turns so much against the spine that no one place stands for the
    /// frames (their mean direction under half a unit long), keeps the line of each frame
    /// ([`derive_missing`]).
    fn set_a_bare_head_on_the_chest(&mut self, motion: &Motion) {
        let (neck, head, chest) = (joint::NECK, joint::NECK + 1, joint::SPINE + 1);
        if self.map.sources[neck - 1] != Source::Extend || self.map.sources[head - 1] != Source::Extend {
            return;
        }
        let Some(top) = self.indices[chest] else { return };
        let below = [joint::SPINE, joint::HIPS].into_iter().find_map(|j| self.indices[j].filter(|&i| i != top));
        let Some(below) = below else { return };
        if motion.skeleton.joints[top].rotation_order().count() != 3 {
            return;
        }
        let mut pose = Pose::default();
        let (mut sum, mut count) = (Vec3::ZERO, 0usize);
        for f in 0..motion.frames() {
            forward_kinematics(&motion.skeleton, motion.local_translations(f), motion.local_rotations(f), &mut pose);
            if let Some(along) = (pose.positions[top] - pose.positions[below]).try_normalize() {
                sum += pose.rotations[top].inverse() * along;
                count += 1;
            }
        }
        let mean = sum / count.max(1) as f32;
        let length = (canonical::bone_length(neck) + canonical::bone_length(head)) / self.scale;
        if count > 0 && mean.is_finite() && mean.length() >= 0.5 && length.is_finite() {
            self.derived_sites[head] = Some(mean.normalize() * length);
            self.end_sites[head] = Some(top);
        }
    }
}

impl JointMap {
    /// Resolves the map's names on `skeleton`; an error lists every source joint it lacks. The scale
    /// comes from the rest pose's legs.
    pub fn bind(&self, skeleton: &Skeleton, path: &Path) -> Result<Binding> {
        self.bind_measured(skeleton, &skeleton.rest_positions(), &[], path)
    }

    /// [`JointMap::bind`] for a motion: the legs are measured in the rest pose with the bones the
    /// first frame keys ([`Motion::keyed_rest_positions`]: a joint's position channels replace its
    /// offset), and in the first frame's pose where they still have no length.
    /// A toe derived below a foot joint that turns is placed in that foot's frame, measured on the
    /// motion (`Binding::turn_bare_toes_with_their_feet`).
    pub fn bind_motion(&self, motion: &Motion, path: &Path) -> Result<Binding> {
        let first = if motion.frames() > 0 { motion.pose(0).positions } else { Vec::new() };
        let mut binding = self.bind_measured(&motion.skeleton, &motion.keyed_rest_positions(), &first, path)?;
        binding.turn_bare_toes_with_their_feet(motion);
        binding.set_a_bare_head_on_the_chest(motion);
        Ok(binding)
    }

    fn bind_measured(&self, skeleton: &Skeleton, rest: &[Vec3], first: &[Vec3], path: &Path) -> Result<Binding> {
        let mut indices = [None; JOINTS];
        let mut end_sites = [None; JOINTS];
        let mut missing = Vec::new();
        for (j, source) in self.sources.iter().enumerate() {
            match source {
                Source::Joint(name) => match skeleton.find(name) {
                    Some(i) => indices[j + 1] = Some(i),
                    None => missing.push(format!("{} (as {name})", NAMES[j + 1])),
                },
                Source::EndSite(name) => match skeleton.find(name) {
                    Some(i) if skeleton.joints[i].end_site.is_some() => end_sites[j + 1] = Some(i),
                    Some(_) => missing.push(format!("{} (as the End Site of {name}, which has none)", NAMES[j + 1])),
                    None => missing.push(format!("{} (as the End Site of {name})", NAMES[j + 1])),
                },
                Source::Extend => {}
            }
        }
        if !missing.is_empty() {
            return Err(Error::UnmappedJoints { path: path.into(), missing: missing.join(", ") });
        }
        let leg_of = |pose: &[Vec3]| {
            let at = |j: usize| indices[j].and_then(|i| pose.get(i).copied());
            let leg = |a, b, c| Some((at(b)? - at(a)?).length() + (at(c)? - at(b)?).length());
            let left = leg(joint::LEFT_UP_LEG, joint::LEFT_LEG, joint::LEFT_FOOT);
            let right = leg(joint::RIGHT_UP_LEG, joint::RIGHT_LEG, joint::RIGHT_FOOT);
            0.5 * (left.unwrap_or(0.0) + right.unwrap_or(0.0))
        };
        let usable = |leg: f32| leg.is_finite() && leg > 1e-6;
        let mut source_leg = leg_of(rest);
        if !usable(source_leg) {
            source_leg = leg_of(first);
        }
        if !usable(source_leg) {
            return Err(Error::Unusable {
                path: path.into(),
                problem: "the rest pose and the first frame have zero-length legs, so the skeleton cannot be scaled"
                    .into(),
            });
        }
        Ok(Binding {
            map: self.clone(),
            indices,
            end_sites,
            derived_sites: [None; JOINTS],
            scale: canonical::leg_length() / source_leg,
            found: None,
        })
    }
}
