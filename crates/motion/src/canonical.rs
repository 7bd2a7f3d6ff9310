//! The canonical skeleton: the original's 21 joints after a reference joint (spec §1.3), in the order
//! the 73 feature channels use. Its rest offsets are those of the CMU 01_01 skeleton that every
//! original database was retargeted onto, with the CMU joints the original drops (LHipJoint, LowerBack,
//! Neck, the shoulders, the finger bases and thumbs; all zero-length there) folded into their children,
//! so the authors' released weights apply to our features. Lengths are in CMU units (≈ 5.644 cm).

use glam::Vec3;

use crate::skeleton::{Channel, Joint, Skeleton};

/// Joints per frame in the features: the reference joint then the 21 body joints.
pub const JOINTS: usize = 22;

/// Canonical joint names; index 0 is the reference joint, which no BVH has.
pub const NAMES: [&str; JOINTS] = [
    "Reference",
    "Hips",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "Spine",
    "Spine1",
    "Neck1",
    "Head",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftHandIndex1",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightHandIndex1",
];

/// Parents, as in the original's `constraints.py` and `AnimationPlot.py`.
pub const PARENTS: [Option<usize>; JOINTS] = {
    let p = [-1i8, 0, 1, 2, 3, 4, 1, 6, 7, 8, 1, 10, 11, 12, 12, 14, 15, 16, 12, 18, 19, 20];
    let mut out = [None; JOINTS];
    let mut j = 1;
    while j < JOINTS {
        out[j] = Some(p[j] as usize);
        j += 1;
    }
    out
};

/// Named joint indices, for the few places that need one joint.
pub mod joint {
    pub const REFERENCE: usize = 0;
    pub const HIPS: usize = 1;
    pub const LEFT_UP_LEG: usize = 2;
    pub const LEFT_LEG: usize = 3;
    pub const LEFT_FOOT: usize = 4;
    pub const LEFT_TOE: usize = 5;
    pub const RIGHT_UP_LEG: usize = 6;
    pub const RIGHT_LEG: usize = 7;
    pub const RIGHT_FOOT: usize = 8;
    pub const RIGHT_TOE: usize = 9;
    pub const SPINE: usize = 10;
    pub const SPINE1: usize = 11;
    pub const NECK: usize = 12;
    pub const LEFT_ARM: usize = 14;
    pub const LEFT_FORE_ARM: usize = 15;
    pub const LEFT_HAND: usize = 16;
    pub const LEFT_HAND_INDEX: usize = 17;
    pub const RIGHT_ARM: usize = 18;
    pub const RIGHT_FORE_ARM: usize = 19;
    pub const RIGHT_HAND: usize = 20;
    pub const RIGHT_HAND_INDEX: usize = 21;
}

/// Rest offsets from each joint's canonical parent (CMU 01_01, CMU units); the reference and the hips
/// have none.
pub const OFFSETS: [[f32; 3]; JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [1.36306, -1.79463, 0.83929],
    [2.44811, -6.72613, 0.0],
    [2.5622, -7.03959, 0.0],
    [0.15764, -0.43311, 2.32255],
    [-1.30552, -1.79463, 0.83929],
    [-2.54253, -6.98555, 0.0],
    [-2.56826, -7.05623, 0.0],
    [-0.16473, -0.45259, 2.36315],
    [0.02827, 2.03559, -0.19338],
    [0.05672, 2.04885, -0.04275],
    [-0.05417, 1.74624, 0.17202],
    [0.10407, 1.76136, -0.12397],
    [3.41658, -0.54535, -0.48323],
    [4.983, 0.0, 0.0],
    [3.48356, 0.0, 0.0],
    [0.71526, 0.0, 0.0],
    [-3.08243, -0.37219, -0.57667],
    [-5.2419, 0.0, 0.0],
    [-3.44417, 0.0, 0.0],
    [-0.62253, 0.0, 0.0],
];

/// Left/right partner of each joint, for mirroring.
pub const MIRROR: [usize; JOINTS] = [0, 1, 6, 7, 8, 9, 2, 3, 4, 5, 10, 11, 12, 13, 18, 19, 20, 21, 14, 15, 16, 17];

/// The canonical joint called `name` (case ignored; the reference joint is not one a user names), or a
/// message that lists the names.
pub fn joint_named(name: &str) -> Result<usize, String> {
    NAMES[1..]
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name))
        .map(|j| j + 1)
        .ok_or_else(|| format!("`{name}` is not a canonical joint; they are {}", NAMES[1..].join(", ")))
}

/// How far the foot falls from the ankle to the toe in the rest pose, in radians below the
/// horizontal, the two sides' mean (10.7°): the pitch of a flat foot in the canonical body.
pub fn foot_pitch() -> f32 {
    0.5 * (pitch(Vec3::from(OFFSETS[joint::LEFT_TOE])) + pitch(Vec3::from(OFFSETS[joint::RIGHT_TOE])))
}

/// How far `foot` (ankle to toe, Y up) falls below the horizontal, in radians.
pub fn pitch(foot: Vec3) -> f32 {
    (-foot.y).atan2(foot.x.hypot(foot.z))
}

/// Bone length of a canonical joint to its parent.
pub fn bone_length(joint: usize) -> f32 {
    Vec3::from(OFFSETS[joint]).length()
}

/// Thigh plus shin, averaged over both legs: the "hip height" of a straight-legged stance that
/// retargeting scales every skeleton to. Measured along the bones, it does not depend on the rest pose,
/// which differs between files (Bandai-Namco's zero pose lies along the X axis).
pub fn leg_length() -> f32 {
    use joint::*;
    let left = bone_length(LEFT_LEG) + bone_length(LEFT_FOOT);
    let right = bone_length(RIGHT_LEG) + bone_length(RIGHT_FOOT);
    0.5 * (left + right)
}

/// The canonical skeleton as a BVH skeleton: 21 joints (no reference joint), the hips as root with
/// position channels, every joint in the CMU rotation order.
pub fn skeleton() -> Skeleton {
    use Channel::*;
    let rotations = [RotationZ, RotationY, RotationX];
    let joints = (1..JOINTS)
        .map(|j| {
            let parent = PARENTS[j].filter(|&p| p != joint::REFERENCE).map(|p| p - 1);
            let mut channels = Vec::with_capacity(6);
            if parent.is_none() {
                channels.extend([PositionX, PositionY, PositionZ]);
            }
            channels.extend(rotations);
            let leaf = !PARENTS.contains(&Some(j));
            Joint {
                name: NAMES[j].to_string(),
                parent,
                offset: Vec3::from(OFFSETS[j]),
                channels,
                end_site: leaf.then_some(Vec3::ZERO),
            }
        })
        .collect();
    Skeleton { joints }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_canonical_skeleton_has_the_original_bone_lengths() {
        // Bone lengths for joints 2..21 from the original's constraints.py, where they coincide with the
        // CMU offsets (the leg and arm bones; the others there are measured differently).
        for (joint, length) in [(3, 7.15), (4, 7.49), (7, 7.43), (8, 7.50), (15, 4.98), (16, 3.48), (19, 5.24)] {
            assert!((bone_length(joint) - length).abs() < 0.01, "joint {} = {}", NAMES[joint], bone_length(joint));
        }
        assert_eq!(skeleton().len(), 21);
        for (j, m) in MIRROR.iter().enumerate() {
            assert_eq!(MIRROR[*m], j);
            assert_eq!(PARENTS[j].map(|p| MIRROR[p]), PARENTS[*m]);
        }
    }
}
