//! Skeletons, animations and forward kinematics.
//!
//! A joint's local transform at a frame is `T(translation) · R(rotation)`; its global transform is its
//! parent's global transform times that. A joint without position channels is translated by its
//! `offset`; one with position channels is translated by the channel values, which replace the
//! offset (the BVH convention that Blender and MotionBuilder follow).

use glam::{Quat, Vec3};

/// One BVH channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    PositionX,
    PositionY,
    PositionZ,
    RotationX,
    RotationY,
    RotationZ,
}

impl Channel {
    pub const fn bvh_name(self) -> &'static str {
        match self {
            Channel::PositionX => "Xposition",
            Channel::PositionY => "Yposition",
            Channel::PositionZ => "Zposition",
            Channel::RotationX => "Xrotation",
            Channel::RotationY => "Yrotation",
            Channel::RotationZ => "Zrotation",
        }
    }

    pub fn from_bvh_name(name: &str) -> Option<Channel> {
        ALL_CHANNELS.into_iter().find(|c| c.bvh_name().eq_ignore_ascii_case(name))
    }

    pub const fn is_rotation(self) -> bool {
        matches!(self, Channel::RotationX | Channel::RotationY | Channel::RotationZ)
    }

    /// The axis this channel moves along or turns about.
    pub const fn axis(self) -> Vec3 {
        match self {
            Channel::PositionX | Channel::RotationX => Vec3::X,
            Channel::PositionY | Channel::RotationY => Vec3::Y,
            Channel::PositionZ | Channel::RotationZ => Vec3::Z,
        }
    }
}

const ALL_CHANNELS: [Channel; 6] = [
    Channel::PositionX,
    Channel::PositionY,
    Channel::PositionZ,
    Channel::RotationX,
    Channel::RotationY,
    Channel::RotationZ,
];

#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent; parents always come before their children.
    pub parent: Option<usize>,
    pub offset: Vec3,
    /// Channels in file order. Rotations compose in this order: `Zrotation Xrotation Yrotation`
    /// means `R = Rz · Rx · Ry`.
    pub channels: Vec<Channel>,
    /// The `End Site` offset, for joints that have one.
    pub end_site: Option<Vec3>,
}

impl Joint {
    pub fn has_position(&self) -> bool {
        self.channels.iter().any(|c| !c.is_rotation())
    }

    /// The rotation channels in composition order.
    pub fn rotation_order(&self) -> impl Iterator<Item = Channel> + '_ {
        self.channels.iter().copied().filter(|c| c.is_rotation())
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
}

impl Skeleton {
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Joint `j`'s parent, its parent's parent, and so on to the root.
    pub fn ancestors(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        let parent = |i: usize| self.joints.get(i).and_then(|joint| joint.parent);
        std::iter::successors(parent(j), move |&p| parent(p))
    }

    /// Whether joint `j` hangs, at any depth, from joint `above`.
    pub fn is_below(&self, j: usize, above: usize) -> bool {
        self.ancestors(j).any(|a| a == above)
    }

    pub fn children(&self, joint: usize) -> impl Iterator<Item = usize> + '_ {
        self.joints.iter().enumerate().filter(move |(_, j)| j.parent == Some(joint)).map(|(i, _)| i)
    }

    /// Global joint positions of the rest pose (every rotation zero, every translation its offset).
    pub fn rest_positions(&self) -> Vec<Vec3> {
        self.positions_along(|j| self.joints[j].offset)
    }

    /// Global joint positions with every rotation zero and joint `j`'s bone `bone(j)`.
    fn positions_along(&self, bone: impl Fn(usize) -> Vec3) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.len());
        for (j, joint) in self.joints.iter().enumerate() {
            let base = joint.parent.map_or(Vec3::ZERO, |p| out[p]);
            out.push(base + bone(j));
        }
        out
    }
}

/// An animation: per frame and joint, a local translation and a local rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub skeleton: Skeleton,
    /// Seconds per frame.
    pub frame_time: f64,
    /// (frames, joints), row-major by frame.
    pub translations: Vec<Vec3>,
    /// (frames, joints), row-major by frame.
    pub rotations: Vec<Quat>,
}

/// Global positions and rotations of one frame.
#[derive(Clone, Debug, Default)]
pub struct Pose {
    pub positions: Vec<Vec3>,
    pub rotations: Vec<Quat>,
}

impl Motion {
    /// A motion of `frames` frames holding the rest pose.
    pub fn rest(skeleton: Skeleton, frames: usize, frame_time: f64) -> Motion {
        let translations = (0..frames).flat_map(|_| skeleton.joints.iter().map(|j| j.offset)).collect();
        let rotations = vec![Quat::IDENTITY; frames * skeleton.len()];
        Motion { skeleton, frame_time, translations, rotations }
    }

    pub fn frames(&self) -> usize {
        self.rotations.len().checked_div(self.skeleton.len()).unwrap_or(0)
    }

    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    pub fn local_translations(&self, frame: usize) -> &[Vec3] {
        let j = self.skeleton.len();
        &self.translations[frame * j..(frame + 1) * j]
    }

    pub fn local_rotations(&self, frame: usize) -> &[Quat] {
        let j = self.skeleton.len();
        &self.rotations[frame * j..(frame + 1) * j]
    }

    /// The rest pose with every bone as the first frame keys it: a joint below the root with
    /// position channels takes its first-frame translation, which its channels put in place of its
    /// offset; every rotation zero. Rigs whose rest offsets are not their bones (Perception Neuron
    /// and SOMA exports key each bone's length every frame; some rigs' offsets are all zero) are
    /// measured by this; for every other rig it is the rest pose.
    pub fn keyed_rest_positions(&self) -> Vec<Vec3> {
        let first = (self.frames() > 0).then(|| self.local_translations(0));
        let joints = &self.skeleton.joints;
        self.skeleton.positions_along(|j| match first {
            Some(first) if joints[j].parent.is_some() && joints[j].has_position() => first[j],
            _ => joints[j].offset,
        })
    }

    /// Forward kinematics of one frame.
    pub fn pose(&self, frame: usize) -> Pose {
        let mut pose = Pose::default();
        forward_kinematics(&self.skeleton, self.local_translations(frame), self.local_rotations(frame), &mut pose);
        pose
    }

    /// Global joint positions of every frame, (frames, joints).
    pub fn global_positions(&self) -> Vec<Vec3> {
        let mut pose = Pose::default();
        let mut out = Vec::with_capacity(self.translations.len());
        for f in 0..self.frames() {
            forward_kinematics(&self.skeleton, self.local_translations(f), self.local_rotations(f), &mut pose);
            out.extend_from_slice(&pose.positions);
        }
        out
    }
}

/// `pose = FK(translations, rotations)`; parents precede children, so one pass suffices.
pub fn forward_kinematics(skeleton: &Skeleton, translations: &[Vec3], rotations: &[Quat], pose: &mut Pose) {
    pose.positions.clear();
    pose.rotations.clear();
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let (position, rotation) = match joint.parent {
            None => (translations[j], rotations[j]),
            Some(p) => {
                let parent = pose.rotations[p];
                (pose.positions[p] + parent * translations[j], (parent * rotations[j]).normalize())
            }
        };
        pose.positions.push(position);
        pose.rotations.push(rotation);
    }
}

/// The rotation of a joint's channel values, in degrees, composed in channel order.
pub fn rotation_from_degrees(order: impl Iterator<Item = (Channel, f32)>) -> Quat {
    let mut q = glam::DQuat::IDENTITY;
    for (channel, degrees) in order {
        q *= glam::DQuat::from_axis_angle(channel.axis().as_dvec3(), f64::from(degrees).to_radians());
    }
    q.normalize().as_quat()
}

/// Euler angles in degrees, in the joint's channel order, such that
/// `rotation_from_degrees(order zip angles) == q`.
pub fn degrees_from_rotation(order: [Channel; 3], q: Quat) -> [f64; 3] {
    use glam::EulerRot;
    let rot = match order {
        [Channel::RotationX, Channel::RotationY, Channel::RotationZ] => EulerRot::XYZ,
        [Channel::RotationX, Channel::RotationZ, Channel::RotationY] => EulerRot::XZY,
        [Channel::RotationY, Channel::RotationX, Channel::RotationZ] => EulerRot::YXZ,
        [Channel::RotationY, Channel::RotationZ, Channel::RotationX] => EulerRot::YZX,
        [Channel::RotationZ, Channel::RotationX, Channel::RotationY] => EulerRot::ZXY,
        _ => EulerRot::ZYX,
    };
    let (a, b, c) = q.as_dquat().normalize().to_euler(rot);
    [a.to_degrees(), b.to_degrees(), c.to_degrees()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_bone() -> Skeleton {
        let joint = |name: &str, parent, offset, channels: &[Channel]| Joint {
            name: name.into(),
            parent,
            offset,
            channels: channels.to_vec(),
            end_site: None,
        };
        use Channel::*;
        Skeleton {
            joints: vec![
                joint("root", None, Vec3::ZERO, &[PositionX, PositionY, PositionZ, RotationZ, RotationX, RotationY]),
                joint("elbow", Some(0), Vec3::new(0.0, 2.0, 0.0), &[RotationZ, RotationX, RotationY]),
                joint("hand", Some(1), Vec3::new(0.0, 1.0, 0.0), &[RotationZ, RotationX, RotationY]),
            ],
        }
    }

    #[test]
    fn forward_kinematics_of_a_bent_arm() {
        let skeleton = two_bone();
        let mut motion = Motion::rest(skeleton, 1, 1.0 / 30.0);
        motion.translations[0] = Vec3::new(1.0, 0.0, 0.0);
        // Root turns 90° about Z: +Y goes to −X. The elbow then turns a further 90° about Z.
        motion.rotations[0] = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        motion.rotations[1] = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let pose = motion.pose(0);
        let expect = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0), Vec3::new(-1.0, -1.0, 0.0)];
        for (got, want) in pose.positions.iter().zip(expect) {
            assert!((*got - want).length() < 1e-6, "{got} != {want}");
        }
    }

    #[test]
    fn euler_angles_round_trip_in_every_order() {
        use Channel::*;
        let orders = [
            [RotationX, RotationY, RotationZ],
            [RotationX, RotationZ, RotationY],
            [RotationY, RotationX, RotationZ],
            [RotationY, RotationZ, RotationX],
            [RotationZ, RotationX, RotationY],
            [RotationZ, RotationY, RotationX],
        ];
        let angles = [[10.0f32, -35.0, 70.0], [-120.0, 20.0, 5.0], [89.0, 45.0, -170.0]];
        for order in orders {
            for a in angles {
                let q = rotation_from_degrees(order.into_iter().zip(a));
                let back = degrees_from_rotation(order, q);
                let q2 = rotation_from_degrees(order.into_iter().zip(back.map(|d| d as f32)));
                assert!(q.dot(q2).abs() > 1.0 - 1e-6, "{order:?} {a:?} -> {back:?}");
            }
        }
    }
}
