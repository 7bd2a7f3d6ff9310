//! Rigs mapped with no joint map written: real Bandai-Namco captures renamed and rebuilt into the
//! conventions users bring (Mixamo, SMPL, the Unreal mannequin, 3ds Max Biped, iClone Character
//! Creator, Xsens, HumanIK, DAZ Genesis 8, Second Life, Vicon, Rigify, …), in other units and Z up, with twist, share, roll and end joints, and
//! without toes. Each must map by itself, and give the features of the capture as it was.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use manifold_motion::automap::{self, Basis, Name, Side};
use manifold_motion::canonical::{JOINTS, NAMES, joint};
use manifold_motion::clip::{self, Clip, Target};
use manifold_motion::features::{Features, Quirks};
use manifold_motion::retarget::{Binding, SkeletonChoice, Source, Up};
use manifold_motion::skeleton::Channel;
use manifold_motion::{Joint, Motion, bvh};

#[path = "support/shared.rs"]
mod shared;

#[test]
fn names_come_apart_into_side_and_words() {
    let cases: [(&str, Option<Side>, &[&str]); 17] = [
        ("lfemur", Some(Side::Left), &["femur"]),
        ("rhumerus", Some(Side::Right), &["humerus"]),
        ("lowerback", None, &["lowerback"]),
        ("mixamorig:LeftUpLeg", Some(Side::Left), &["up", "leg"]),
        ("LHipJoint", Some(Side::Left), &["hip", "joint"]),
        ("Bip01 R Thigh", Some(Side::Right), &["bip", "thigh"]),
        ("thigh_twist_01_l", Some(Side::Left), &["thigh", "twist"]),
        ("CC_Base_L_Calf", Some(Side::Left), &["cc", "base", "calf"]),
        ("RightUpperLeg", Some(Side::Right), &["upper", "leg"]),
        ("L5", None, &["l"]),
        ("upperarm.R", Some(Side::Right), &["upperarm"]),
        ("Character1_LeftForeArm", Some(Side::Left), &["character", "fore", "arm"]),
        ("Toe0Nub", None, &["toe", "nub"]),
        ("left_wrist", Some(Side::Left), &["wrist"]),
        ("Spine01", None, &["spine"]),
        ("Skeleton1_LFArm", Some(Side::Left), &["skeleton", "farm"]),
        ("RUArm", Some(Side::Right), &["uarm"]),
    ];
    for (name, side, words) in cases {
        let parsed = Name::parse(name);
        assert_eq!(parsed.side, side, "{name}");
        assert_eq!(parsed.words, words, "{name}");
    }
    for helper in ["thigh_twist_01_l", "CC_Base_L_KneeShareBone", "LeftUpLegRoll", "HeadTop_End", "Bip01 L Toe0Nub"] {
        assert!(Name::parse(helper).is_helper(), "{helper} is a helper");
    }
    for joint in ["LeftUpLeg", "calf_l", "L5", "Bip01 Pelvis", "CC_Base_L_Upperarm"] {
        assert!(!Name::parse(joint).is_helper(), "{joint} is no helper");
    }
}

/// A capture rebuilt joint by joint: renamed, with joints added and removed, turned and scaled,
/// keeping every joint's world position.
struct Rebuild {
    motion: Motion,
}

impl Rebuild {
    fn index(&self, name: &str) -> usize {
        self.motion.skeleton.find(name).unwrap_or_else(|| panic!("no joint {name}"))
    }

    fn rename(mut self, names: &[(&str, &str)]) -> Self {
        for (from, to) in names {
            let j = self.index(from);
            self.motion.skeleton.joints[j].name = to.to_string();
        }
        self
    }

    /// Joint `new` inserted at `at` (an index), its values `value(frame)`; `moved` are reparented to it.
    fn insert(mut self, at: usize, joint: Joint, value: impl Fn(usize) -> (Vec3, Quat), moved: &[usize]) -> Self {
        let old = self.motion.skeleton.len();
        let frames = self.motion.frames();
        let shift = |j: usize| if j >= at { j + 1 } else { j };
        let mut joints = self.motion.skeleton.joints.clone();
        for j in &mut joints {
            j.parent = j.parent.map(shift);
        }
        joints.insert(at, joint);
        for &m in moved {
            joints[m].parent = Some(at);
        }
        let (mut t, mut r) = (Vec::new(), Vec::new());
        for f in 0..frames {
            for j in 0..old {
                if j == at {
                    let (tv, rv) = value(f);
                    t.push(tv);
                    r.push(rv);
                }
                t.push(self.motion.translations[f * old + j]);
                r.push(self.motion.rotations[f * old + j]);
            }
            if at == old {
                let (tv, rv) = value(f);
                t.push(tv);
                r.push(rv);
            }
        }
        self.motion.skeleton.joints = joints;
        self.motion.translations = t;
        self.motion.rotations = r;
        self
    }

    /// A zero-length joint between `child` and its parent (as CMU's LHipJoint): nothing moves.
    fn between(self, child: &str, name: &str) -> Self {
        let c = self.index(child);
        let parent = self.motion.skeleton.joints[c].parent;
        let channels = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
        let joint = Joint { name: name.into(), parent, offset: Vec3::ZERO, channels, end_site: None };
        self.insert(c, joint, |_| (Vec3::ZERO, Quat::IDENTITY), &[c + 1])
    }

    /// A joint half way along the bone to `child` (the far part of a bone split in two, as Rigify's
    /// `DEF-thigh.L.001`): it takes half the child's offset and translation, and nothing moves.
    fn split(mut self, child: &str, name: &str) -> Self {
        let c = self.index(child);
        let n = self.motion.skeleton.len();
        let half: Vec<Vec3> = (0..self.motion.frames()).map(|f| self.motion.translations[f * n + c] * 0.5).collect();
        for f in 0..self.motion.frames() {
            self.motion.translations[f * n + c] *= 0.5;
        }
        let near = &mut self.motion.skeleton.joints[c];
        near.offset *= 0.5;
        let joint = Joint { name: name.into(), channels: near.channels.clone(), end_site: None, ..near.clone() };
        self.insert(c, joint, move |f| (half[f], Quat::IDENTITY), &[c + 1])
    }

    /// A helper leaf under `parent` that turns on its own (a twist bone, an IK target, an end marker).
    fn leaf(self, parent: &str, name: &str) -> Self {
        let p = self.index(parent);
        let at = self.motion.skeleton.len();
        let offset = Vec3::new(1.5, -2.0, 0.5);
        let channels = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
        let joint = Joint { name: name.into(), parent: Some(p), offset, channels, end_site: Some(Vec3::Y) };
        self.insert(at, joint, move |f| (offset, Quat::from_rotation_x(0.01 * f as f32)), &[])
    }

    /// The leaf joint `name` removed, its parent given an End Site where it was in the first frame.
    fn without(mut self, name: &str) -> Self {
        let j = self.index(name);
        let old = self.motion.skeleton.len();
        assert!(self.motion.skeleton.children(j).next().is_none(), "{name} is a leaf");
        let parent = self.motion.skeleton.joints[j].parent.unwrap();
        self.motion.skeleton.joints[parent].end_site = Some(self.motion.translations[j]);
        self.motion.skeleton.joints.remove(j);
        for joint in &mut self.motion.skeleton.joints {
            joint.parent = joint.parent.map(|p| if p > j { p - 1 } else { p });
        }
        let keep = |i: usize| i % old != j;
        self.motion.translations =
            self.motion.translations.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, v)| *v).collect();
        self.motion.rotations =
            self.motion.rotations.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, v)| *v).collect();
        self
    }

    /// Every length times `k`, as a file in another unit.
    fn scaled(mut self, k: f32) -> Self {
        for j in &mut self.motion.skeleton.joints {
            j.offset *= k;
            j.end_site = j.end_site.map(|e| e * k);
        }
        self.motion.translations.iter_mut().for_each(|t| *t *= k);
        self
    }

    /// The whole capture turned by `q` (a Z-up file from a Y-up one): offsets and translations
    /// turned, local rotations conjugated, so every world position is `q` times the old one.
    fn turned(mut self, q: Quat) -> Self {
        for j in &mut self.motion.skeleton.joints {
            j.offset = q * j.offset;
            j.end_site = j.end_site.map(|e| q * e);
        }
        self.motion.translations.iter_mut().for_each(|t| *t = q * *t);
        self.motion.rotations.iter_mut().for_each(|r| *r = (q * *r * q.inverse()).normalize());
        self
    }

    /// Every offset zero, as files whose position channels carry the bones: a rest pose that says
    /// nothing. (The Bandai captures have position channels on every joint, so nothing moves.)
    fn without_rest(mut self) -> Self {
        for j in self.motion.skeleton.joints.iter_mut().filter(|j| j.has_position()) {
            j.offset = Vec3::ZERO;
        }
        self
    }

    /// Joint `name` taken out, its children hung from its parent with its transform folded into
    /// theirs, so every other joint stays where it was (the Bandai captures have position channels
    /// on every joint to carry the folded bones).
    fn merged(mut self, name: &str) -> Self {
        let j = self.index(name);
        let n = self.motion.skeleton.len();
        let parent = self.motion.skeleton.joints[j].parent;
        let children: Vec<usize> = self.motion.skeleton.children(j).collect();
        for f in 0..self.motion.frames() {
            let (tj, rj) = (self.motion.translations[f * n + j], self.motion.rotations[f * n + j]);
            for &c in &children {
                let t = &mut self.motion.translations[f * n + c];
                *t = tj + rj * *t;
                let r = &mut self.motion.rotations[f * n + c];
                *r = (rj * *r).normalize();
            }
        }
        for &c in &children {
            let joint = &mut self.motion.skeleton.joints[c];
            joint.offset = self.motion.translations[c];
            joint.parent = parent;
        }
        for joint in &mut self.motion.skeleton.joints {
            joint.parent = joint.parent.map(|p| if p > j { p - 1 } else { p });
        }
        self.motion.skeleton.joints.remove(j);
        let keep = |i: usize| i % n != j;
        self.motion.translations =
            self.motion.translations.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, v)| *v).collect();
        self.motion.rotations =
            self.motion.rotations.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, v)| *v).collect();
        self
    }

    /// Every position channel dropped, each joint's bone taken from its first frame: a rig made for
    /// motion in place (three.js's `pirouette.bvh` has rotations alone on its root), standing where
    /// the capture starts.
    fn in_place(mut self) -> Self {
        let n = self.motion.skeleton.len();
        for (j, joint) in self.motion.skeleton.joints.iter_mut().enumerate() {
            joint.channels.retain(|c| c.is_rotation());
            joint.offset = self.motion.translations[j];
        }
        for (i, t) in self.motion.translations.iter_mut().enumerate() {
            *t = self.motion.skeleton.joints[i % n].offset;
        }
        self
    }

    /// The End Site of `parent` made a joint `name` (an end marker, as some exporters write the tip
    /// of a foot), with an End Site of its own: every point stays where it was.
    fn end_joint(self, parent: &str, name: &str) -> Self {
        let p = self.index(parent);
        let at = self.motion.skeleton.len();
        let offset = self.motion.skeleton.joints[p].end_site.expect("the parent has an End Site");
        let mut rebuilt = self;
        rebuilt.motion.skeleton.joints[p].end_site = None;
        let channels = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
        let joint = Joint { name: name.into(), parent: Some(p), offset, channels, end_site: Some(Vec3::ZERO) };
        rebuilt.insert(at, joint, move |_| (offset, Quat::IDENTITY), &[])
    }

    /// Every offset with position channels times `k`, the channels keeping the bones: a rest pose
    /// whose lengths are not the ones the frames key, as Perception Neuron's and SOMA's exports
    /// have it (their suits and solvers key each bone's length every frame).
    fn keyed_bones(mut self, k: f32) -> Self {
        for j in self.motion.skeleton.joints.iter_mut().filter(|j| j.parent.is_some() && j.has_position()) {
            j.offset *= k;
        }
        self
    }

    /// A finger under `hand` held bent the whole clip: no canonical joint places it.
    fn finger(self, hand: &str, name: &str, bend: Quat) -> Self {
        let h = self.index(hand);
        let at = self.motion.skeleton.len();
        let offset = Vec3::new(6.0, -1.0, 1.5);
        let channels = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
        let joint = Joint { name: name.into(), parent: Some(h), offset, channels, end_site: Some(Vec3::X * 3.0) };
        self.insert(at, joint, move |_| (offset, bend), &[])
    }

    /// Written to disk as BVH, for the reader to take back.
    fn write(&self, dir: &Path, name: &str) -> PathBuf {
        let path = dir.join(format!("{name}.bvh"));
        bvh::write(&self.motion, &path).unwrap();
        path
    }
}

const L: [&str; 9] =
    ["UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L", ""];

/// The Bandai joint names, left and right, renamed by a convention's pattern (`{s}` for its side word).
fn sided(names: [&str; 8], left: &str, right: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (k, to) in names.iter().enumerate() {
        for (side, word) in [("_L", left), ("_R", right)] {
            out.push((L[k].replace("_L", side), to.replace("{s}", word)));
        }
    }
    out
}

fn rename(r: Rebuild, sides: Vec<(String, String)>, middle: &[(&str, &str)]) -> Rebuild {
    let mut all: Vec<(&str, &str)> = sides.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    all.extend_from_slice(middle);
    r.rename(&all)
}

fn poser_rig(base: Rebuild) -> Rebuild {
    rename(
        base,
        sided(["{s}thigh", "{s}shin", "{s}foot", "{s}toe", "{s}collar", "{s}shldr", "{s}forearm", "{s}hand"], "l", "r"),
        &[
            ("joint_Root", "Figure"),
            ("Hips", "hip"),
            ("Spine", "abdomen"),
            ("Chest", "chest"),
            ("Neck", "neck"),
            ("Head", "head"),
        ],
    )
    .between("lthigh", "lbuttock")
    .between("rthigh", "rbuttock")
    .without("ltoe")
    .without("rtoe")
    .without("head")
}

/// NVIDIA's SOMA, as its retargeter's files have it: a `Root` above the hips, `LeftLeg` the thigh
/// and `LeftShin` the shin, `Spine1`, `Spine2`, `Chest`, `Neck1`, `Neck2`, end joints, six channels
/// on every joint (the Bandai captures have them), and rest offsets that are not the bones the
/// frames key.
fn soma_rig(base: Rebuild) -> Rebuild {
    rename(
        base,
        sided(
            ["{s}Leg", "{s}Shin", "{s}Foot", "{s}ToeBase", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Root"),
            ("Hips", "Hips"),
            ("Spine", "Spine1"),
            ("Chest", "Chest"),
            ("Neck", "Neck1"),
            ("Head", "Head"),
        ],
    )
    .between("Chest", "Spine2")
    .between("Head", "Neck2")
    .leaf("Head", "HeadEnd")
    .leaf("LeftToeBase", "LeftToeEnd")
    .leaf("RightToeBase", "RightToeEnd")
    .keyed_bones(0.95)
}

/// Each convention's rig, built from the capture.
fn rigs(source: &Motion) -> Vec<(&'static str, Rebuild)> {
    let base = || Rebuild { motion: source.clone() };
    let x_to_z_up = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let mixamo = rename(
        base(),
        sided(
            [
                "mixamorig:{s}UpLeg",
                "mixamorig:{s}Leg",
                "mixamorig:{s}Foot",
                "mixamorig:{s}ToeBase",
                "mixamorig:{s}Shoulder",
                "mixamorig:{s}Arm",
                "mixamorig:{s}ForeArm",
                "mixamorig:{s}Hand",
            ],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Armature"),
            ("Hips", "mixamorig:Hips"),
            ("Spine", "mixamorig:Spine"),
            ("Chest", "mixamorig:Spine1"),
            ("Neck", "mixamorig:Neck"),
            ("Head", "mixamorig:Head"),
        ],
    )
    .between("mixamorig:Neck", "mixamorig:Spine2")
    .leaf("mixamorig:Head", "mixamorig:HeadTop_End")
    .leaf("mixamorig:LeftToeBase", "mixamorig:LeftToe_End")
    .leaf("mixamorig:RightToeBase", "mixamorig:RightToe_End");
    // SMPL's names, in metres.
    let smpl_named = || {
        rename(
            base(),
            sided(
                [
                    "{s}_Hip",
                    "{s}_Knee",
                    "{s}_Ankle",
                    "{s}_Foot",
                    "{s}_Collar",
                    "{s}_Shoulder",
                    "{s}_Elbow",
                    "{s}_Wrist",
                ],
                "L",
                "R",
            ),
            &[
                ("joint_Root", "root"),
                ("Hips", "Pelvis"),
                ("Spine", "Spine1"),
                ("Chest", "Spine3"),
                ("Neck", "Neck"),
                ("Head", "Head"),
            ],
        )
        .between("Spine3", "Spine2")
    };
    // Without its foot joints (the toes are the ankles' End Sites).
    let smpl = smpl_named().without("L_Foot").without("R_Foot").scaled(0.01);
    // SMPL's 24 joints as its exporters write them: the toes `L_Foot`, and `L_Hand` an end joint
    // past the wrist, named as the hand is in other rigs. Here it stands where the wrist is (the
    // captures' hands end in zero-length End Sites), so it gives the hand no direction and the
    // index is derived, as the captures' own is; taken as the index, it put it on the wrist.
    let smpl24 = smpl_named().end_joint("L_Wrist", "L_Hand").end_joint("R_Wrist", "R_Hand").scaled(0.01);
    // The Unreal mannequin, Z up.
    let unreal = rename(
        base(),
        sided(
            [
                "thigh_{s}",
                "calf_{s}",
                "foot_{s}",
                "ball_{s}",
                "clavicle_{s}",
                "upperarm_{s}",
                "lowerarm_{s}",
                "hand_{s}",
            ],
            "l",
            "r",
        ),
        &[
            ("joint_Root", "root"),
            ("Hips", "pelvis"),
            ("Spine", "spine_01"),
            ("Chest", "spine_03"),
            ("Neck", "neck_01"),
            ("Head", "head"),
        ],
    )
    .between("spine_03", "spine_02")
    .leaf("thigh_l", "thigh_twist_01_l")
    .leaf("thigh_r", "thigh_twist_01_r")
    .leaf("calf_l", "calf_twist_01_l")
    .leaf("upperarm_l", "upperarm_twist_01_l")
    .leaf("lowerarm_r", "lowerarm_twist_01_r")
    .leaf("root", "ik_foot_root")
    .leaf("ik_foot_root", "ik_foot_l")
    .leaf("root", "ik_hand_root")
    .turned(x_to_z_up);
    // 3ds Max Biped: names with spaces, in inches, Z up.
    let biped = rename(
        base(),
        sided(
            [
                "Bip01 {s} Thigh",
                "Bip01 {s} Calf",
                "Bip01 {s} Foot",
                "Bip01 {s} Toe0",
                "Bip01 {s} Clavicle",
                "Bip01 {s} UpperArm",
                "Bip01 {s} Forearm",
                "Bip01 {s} Hand",
            ],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "Bip01"),
            ("Hips", "Bip01 Pelvis"),
            ("Spine", "Bip01 Spine"),
            ("Chest", "Bip01 Spine1"),
            ("Neck", "Bip01 Neck"),
            ("Head", "Bip01 Head"),
        ],
    )
    .leaf("Bip01 Head", "Bip01 HeadNub")
    .leaf("Bip01 L Toe0", "Bip01 L Toe0Nub")
    .leaf("Bip01", "Bip01 Footsteps")
    .scaled(1.0 / 2.54)
    .turned(x_to_z_up);
    // iClone Character Creator: twist and share bones, the neck made of twist bones.
    let mut cc = rename(
        base(),
        sided(
            [
                "CC_Base_{s}_Thigh",
                "CC_Base_{s}_Calf",
                "CC_Base_{s}_Foot",
                "CC_Base_{s}_ToeBase",
                "CC_Base_{s}_Clavicle",
                "CC_Base_{s}_Upperarm",
                "CC_Base_{s}_Forearm",
                "CC_Base_{s}_Hand",
            ],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "CC_Base_BoneRoot"),
            ("Hips", "CC_Base_Hip"),
            ("Spine", "CC_Base_Waist"),
            ("Chest", "CC_Base_Spine02"),
            ("Neck", "CC_Base_NeckTwist02"),
            ("Head", "CC_Base_Head"),
        ],
    )
    .between("CC_Base_NeckTwist02", "CC_Base_NeckTwist01")
    .between("CC_Base_L_Thigh", "CC_Base_Pelvis");
    // Both thighs under the pelvis, as iClone has them.
    let pelvis = cc.index("CC_Base_Pelvis");
    let right = cc.index("CC_Base_R_Thigh");
    cc.motion.skeleton.joints[right].parent = Some(pelvis);
    for (s, bone) in [("L", "Thigh"), ("R", "Thigh"), ("L", "Calf"), ("R", "Calf"), ("L", "Upperarm"), ("R", "Forearm")]
    {
        cc = cc.leaf(&format!("CC_Base_{s}_{bone}"), &format!("CC_Base_{s}_{bone}Twist01"));
    }
    for (s, bone) in [("L", "Knee"), ("R", "Knee"), ("L", "Elbow"), ("R", "Elbow")] {
        let parent = if bone == "Knee" { format!("CC_Base_{s}_Calf") } else { format!("CC_Base_{s}_Forearm") };
        cc = cc.leaf(&parent, &format!("CC_Base_{s}_{bone}ShareBone"));
    }
    cc = cc.leaf("CC_Base_L_ToeBase", "CC_Base_L_ToeBaseShareBone").leaf("CC_Base_Head", "CC_Base_FacialBone");
    let xsens = rename(
        base(),
        sided(
            ["{s}UpperLeg", "{s}LowerLeg", "{s}Foot", "{s}Toe", "{s}Shoulder", "{s}UpperArm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Reference"),
            ("Hips", "Pelvis"),
            ("Spine", "L5"),
            ("Chest", "T8"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("T8", "T12")
    .between("T12", "L3");
    let no_rest = Rebuild { motion: xsens.motion.clone() }.without_rest();
    let humanik = rename(
        base(),
        sided(
            [
                "Character1_{s}UpLeg",
                "Character1_{s}Leg",
                "Character1_{s}Foot",
                "Character1_{s}ToeBase",
                "Character1_{s}Shoulder",
                "Character1_{s}Arm",
                "Character1_{s}ForeArm",
                "Character1_{s}Hand",
            ],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Character1_Reference"),
            ("Hips", "Character1_Hips"),
            ("Spine", "Character1_Spine"),
            ("Chest", "Character1_Spine1"),
            ("Neck", "Character1_Neck"),
            ("Head", "Character1_Head"),
        ],
    )
    .leaf("Character1_LeftUpLeg", "Character1_LeftUpLegRoll")
    .leaf("Character1_RightLeg", "Character1_RightLegRoll")
    .leaf("Character1_LeftForeArm", "Character1_LeftForeArmRoll");
    // AdvancedSkeleton (Maya): `_M` for the middle, `Hip_L` the thigh, `Shoulder_L` the upper arm,
    // `Scapula_L` the collar, and each limb bone cut in parts (`HipPart1_L`, `HipPart2_L`).
    let mut advanced = rename(
        base(),
        sided(
            ["Hip_{s}", "Knee_{s}", "Ankle_{s}", "Toes_{s}", "Scapula_{s}", "Shoulder_{s}", "Elbow_{s}", "Wrist_{s}"],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "Main"),
            ("Hips", "Root_M"),
            ("Spine", "Spine1_M"),
            ("Chest", "Chest_M"),
            ("Neck", "Neck_M"),
            ("Head", "Head_M"),
        ],
    )
    .between("Head_M", "NeckPart1_M")
    .leaf("Head_M", "HeadEnd_M");
    for s in ["L", "R"] {
        advanced = advanced
            .split(&format!("Knee_{s}"), &format!("HipPart1_{s}"))
            .split(&format!("Knee_{s}"), &format!("HipPart2_{s}"))
            .split(&format!("Ankle_{s}"), &format!("KneePart1_{s}"))
            .split(&format!("Elbow_{s}"), &format!("ShoulderPart1_{s}"))
            .split(&format!("Wrist_{s}"), &format!("ElbowPart1_{s}"))
            .leaf(&format!("Toes_{s}"), &format!("ToesEnd_{s}"));
    }
    // LAFAN1 (Ubisoft La Forge): the names `--skeleton auto` once knew none of.
    let lafan = rename(
        base(),
        sided(
            ["{s}UpLeg", "{s}Leg", "{s}Foot", "{s}Toe", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Root"),
            ("Hips", "Hips"),
            ("Spine", "Spine"),
            ("Chest", "Spine1"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("Neck", "Spine2");
    // Unity's Humanoid avatar names.
    let unity = rename(
        base(),
        sided(
            [
                "{s}UpperLeg",
                "{s}LowerLeg",
                "{s}Foot",
                "{s}Toes",
                "{s}Shoulder",
                "{s}UpperArm",
                "{s}LowerArm",
                "{s}Hand",
            ],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Root"),
            ("Hips", "Hips"),
            ("Spine", "Spine"),
            ("Chest", "Chest"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("Neck", "UpperChest");
    // Rokoko Studio: thigh and shin, four spine joints.
    let rokoko = rename(
        base(),
        sided(
            ["{s}Thigh", "{s}Shin", "{s}Foot", "{s}Toe", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Reference"),
            ("Hips", "Hips"),
            ("Spine", "Spine1"),
            ("Chest", "Spine3"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("Spine3", "Spine2")
    .between("Neck", "Spine4");
    // Perception Neuron: no toes (the feet end in End Sites), four spine joints, a head end.
    let neuron = rename(
        base(),
        sided(
            ["{s}UpLeg", "{s}Leg", "{s}Foot", "{s}Toe", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Robot"),
            ("Hips", "Hips"),
            ("Spine", "Spine"),
            ("Chest", "Spine2"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("Spine2", "Spine1")
    .between("Neck", "Spine3")
    .without("LeftToe")
    .without("RightToe")
    .leaf("Head", "HeadEnd");
    // The same, its feet ending in end joints rather than End Sites: the toe is the end joint.
    let neuron_ends = Rebuild { motion: neuron.motion.clone() }
        .end_joint("LeftFoot", "LeftFoot_End")
        .end_joint("RightFoot", "RightFoot_End");
    // Poser and the older Biovision exports, as three.js's `pirouette.bvh`: sides glued on in lower
    // case, buttock joints above the thighs, and neither toes nor a head: the feet and the neck end in
    // End Sites, the top of the head being the neck's.
    let poser = poser_rig(base());
    // The same, its neck ending in an end joint rather than an End Site: the head is the end joint.
    let poser_end = poser_rig(base()).end_joint("neck", "neck_End");
    // OptiTrack Motive: the asset's name as a prefix, one-letter sides, `UArm` and `FArm`.
    let motive = rename(
        base(),
        sided(
            [
                "Skeleton1_{s}Thigh",
                "Skeleton1_{s}Shin",
                "Skeleton1_{s}Foot",
                "Skeleton1_{s}Toe",
                "Skeleton1_{s}Shoulder",
                "Skeleton1_{s}UArm",
                "Skeleton1_{s}FArm",
                "Skeleton1_{s}Hand",
            ],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "Skeleton1"),
            ("Hips", "Skeleton1_Hip"),
            ("Spine", "Skeleton1_Ab"),
            ("Chest", "Skeleton1_Chest"),
            ("Neck", "Skeleton1_Neck"),
            ("Head", "Skeleton1_Head"),
        ],
    );
    // SMPL-X: lower-case words, `left_hip` the thigh and `left_shoulder` the upper arm, in metres,
    // with a jaw and eyes.
    let smplx = rename(
        base(),
        sided(
            ["{s}_hip", "{s}_knee", "{s}_ankle", "{s}_foot", "{s}_collar", "{s}_shoulder", "{s}_elbow", "{s}_wrist"],
            "left",
            "right",
        ),
        &[
            ("joint_Root", "root"),
            ("Hips", "pelvis"),
            ("Spine", "spine1"),
            ("Chest", "spine3"),
            ("Neck", "neck"),
            ("Head", "head"),
        ],
    )
    .between("spine3", "spine2")
    .leaf("head", "jaw")
    .leaf("head", "left_eye_smplhf")
    .leaf("head", "right_eye_smplhf")
    .scaled(0.01);
    // DAZ Genesis 8: every long bone in a bend and a twist half, the legs under a pelvis below
    // the hip, two joints each for the abdomen, chest and neck, metatarsals before the toes.
    let mut genesis = rename(
        base(),
        sided(
            ["{s}ThighBend", "{s}Shin", "{s}Foot", "{s}Toe", "{s}Collar", "{s}ShldrBend", "{s}ForearmBend", "{s}Hand"],
            "l",
            "r",
        ),
        &[
            ("joint_Root", "Genesis8Female"),
            ("Hips", "hip"),
            ("Spine", "abdomenLower"),
            ("Chest", "chestLower"),
            ("Neck", "neckLower"),
            ("Head", "head"),
        ],
    );
    for s in ["l", "r"] {
        for (child, name) in
            [("Shin", "ThighTwist"), ("ForearmBend", "ShldrTwist"), ("Hand", "ForearmTwist"), ("Toe", "Metatarsals")]
        {
            genesis = genesis.between(&format!("{s}{child}"), &format!("{s}{name}"));
        }
    }
    let mut genesis = genesis
        .between("chestLower", "abdomenUpper")
        .between("neckLower", "chestUpper")
        .between("head", "neckUpper")
        .between("lThighBend", "pelvis")
        .leaf("head", "lEye")
        .leaf("head", "rEye");
    let pelvis = genesis.index("pelvis");
    let right = genesis.index("rThighBend");
    genesis.motion.skeleton.joints[right].parent = Some(pelvis);
    // Second Life's avatar skeleton: `m` before every name and the side after it; `mHip` is the
    // thigh, `mShoulder` the upper arm, `mFoot` the ball of the foot and `mToe` its tip.
    let second_life = rename(
        base(),
        sided(
            ["mHip{s}", "mKnee{s}", "mAnkle{s}", "mFoot{s}", "mCollar{s}", "mShoulder{s}", "mElbow{s}", "mWrist{s}"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "mRoot"),
            ("Hips", "mPelvis"),
            ("Spine", "mTorso"),
            ("Chest", "mChest"),
            ("Neck", "mNeck"),
            ("Head", "mHead"),
        ],
    )
    .leaf("mFootLeft", "mToeLeft")
    .leaf("mFootRight", "mToeRight")
    .leaf("mHead", "mSkull");
    // Vicon Shogun and the SFU captures: CMU's names with four spine joints, two in the neck, a heel.
    let vicon = rename(
        base(),
        sided(
            ["{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Solving"),
            ("Hips", "Hips"),
            ("Spine", "Spine1"),
            ("Chest", "Spine3"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .between("Spine1", "Spine")
    .between("Spine3", "Spine2")
    .between("Head", "Neck1")
    .leaf("LeftToeBase", "LeftToeBase_End")
    .leaf("RightToeBase", "RightToeBase_End")
    // A heel beside the toe is a second foot that is no ball of the foot.
    .leaf("LeftFoot", "LeftFootHeel");
    // Blender's Rigify, its deform bones as a game export has them, in metres: a spine of
    // `DEF-spine` to `DEF-spine.006` with the head at the top and nothing named as a head, every
    // limb bone in two halves (`DEF-thigh.L`, `DEF-thigh.L.001` half way down), palms, a pelvis
    // and breast bones beside the spine.
    let mut rigify = rename(
        base(),
        sided(
            [
                "DEF-thigh.{s}",
                "DEF-shin.{s}",
                "DEF-foot.{s}",
                "DEF-toe.{s}",
                "DEF-shoulder.{s}",
                "DEF-upper_arm.{s}",
                "DEF-forearm.{s}",
                "DEF-hand.{s}",
            ],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "root"),
            ("Hips", "DEF-spine"),
            ("Spine", "DEF-spine.001"),
            ("Chest", "DEF-spine.003"),
            ("Neck", "DEF-spine.004"),
            ("Head", "DEF-spine.006"),
        ],
    )
    .between("DEF-spine.003", "DEF-spine.002")
    .between("DEF-spine.006", "DEF-spine.005");
    for s in ["L", "R"] {
        for (child, near) in [("shin", "thigh"), ("foot", "shin"), ("forearm", "upper_arm"), ("hand", "forearm")] {
            rigify = rigify.split(&format!("DEF-{child}.{s}"), &format!("DEF-{near}.{s}.001"));
        }
        rigify = rigify
            .leaf(&format!("DEF-hand.{s}"), &format!("DEF-palm.01.{s}"))
            .leaf("DEF-spine", &format!("DEF-pelvis.{s}"))
            .leaf("DEF-spine.003", &format!("DEF-breast.{s}"));
    }
    let rigify = rigify.scaled(0.01);
    // Rigify's metarig, the bones a user lays out before generating: the same spine, whole limb
    // bones, and a heel beside the toe.
    let metarig = rename(
        base(),
        sided(
            [
                "thigh.{s}",
                "shin.{s}",
                "foot.{s}",
                "toe.{s}",
                "shoulder.{s}",
                "upper_arm.{s}",
                "forearm.{s}",
                "hand.{s}",
            ],
            "L",
            "R",
        ),
        &[
            ("joint_Root", "metarig"),
            ("Hips", "spine"),
            ("Spine", "spine.001"),
            ("Chest", "spine.003"),
            ("Neck", "spine.004"),
            ("Head", "spine.006"),
        ],
    )
    .between("spine.003", "spine.002")
    .between("spine.006", "spine.005")
    .leaf("foot.L", "heel.02.L")
    .leaf("foot.R", "heel.02.R");
    // Kinect v2's joint types, as its BVH exporters name the bones: no clavicle, so `ShoulderLeft`
    // is the upper arm, `HipLeft` the thigh and `FootLeft` the toe past `AnkleLeft`; `HandLeft` an
    // end joint past the wrist.
    let kinect = rename(
        base(),
        sided(
            ["Hip{s}", "Knee{s}", "Ankle{s}", "Foot{s}", "Clavicle{s}", "Shoulder{s}", "Elbow{s}", "Wrist{s}"],
            "Left",
            "Right",
        ),
        &[
            ("joint_Root", "Kinect"),
            ("Hips", "SpineBase"),
            ("Spine", "SpineMid"),
            ("Chest", "SpineShoulder"),
            ("Neck", "Neck"),
            ("Head", "Head"),
        ],
    )
    .merged("ClavicleLeft")
    .merged("ClavicleRight")
    .end_joint("WristLeft", "HandLeft")
    .end_joint("WristRight", "HandRight");
    vec![
        ("rigify", rigify),
        ("kinect", kinect),
        ("rigify-metarig", metarig),
        ("genesis8", genesis),
        ("second-life", second_life),
        ("vicon", vicon),
        ("lafan1", lafan),
        ("advanced-skeleton", advanced),
        ("unity-humanoid", unity),
        ("rokoko", rokoko),
        ("perception-neuron", neuron),
        ("foot-end-joints", neuron_ends),
        ("soma", soma_rig(base())),
        ("poser", poser),
        ("poser-end-joint", poser_end),
        ("optitrack-motive", motive),
        ("smpl-x", smplx),
        ("mixamo", mixamo),
        ("smpl", smpl),
        ("smpl-24", smpl24),
        ("unreal", unreal),
        ("biped", biped),
        ("iclone-cc", cc),
        ("xsens", xsens),
        ("xsens-no-rest", no_rest),
        ("humanik", humanik),
    ]
}

/// The mean distance, over the first `frames` frames, between where two motions on the bound skeleton
/// put the canonical joints the map places: joints and End Sites (a toe at the end of the foot) alike.
fn round_trip(binding: &Binding, a: &Motion, b: &Motion, frames: usize) -> f64 {
    let (pa, pb) = (binding.mapped_points(a), binding.mapped_points(b));
    let pairs: Vec<f64> = pa[..frames * JOINTS]
        .iter()
        .zip(&pb[..frames * JOINTS])
        .filter_map(|(p, q)| Some(f64::from((p.as_ref()? - q.as_ref()?).length())))
        .collect();
    pairs.iter().sum::<f64>() / pairs.len().max(1) as f64
}

/// A clip's features written back onto its own rig by IK, measured as [`round_trip`] measures, in
/// centimetres.
fn round_trip_of(clip: &Clip) -> f64 {
    let f = clip.features(Quirks::Corrected);
    let back = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&clip.source, &clip.binding)).unwrap();
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    round_trip(&clip.binding, &input, &back, f.frames().min(input.frames())) * clip.binding.map.unit_cm
}

/// How far, in centimetres on average over the frames, `clip`'s features put canonical joint `j`
/// from where `original`'s put it: a derived joint against the real one it stands for.
fn offset_cm(original: &Features, clip: &Clip, features: &Features, j: usize) -> f32 {
    let (a, b) = (clip::world_positions(original), clip::world_positions(features));
    let frames = original.frames().min(features.frames());
    let sum: f32 = (0..frames).map(|f| (a[f * JOINTS + j] - b[f * JOINTS + j]).length()).sum();
    sum / frames.max(1) as f32 * clip.binding.cm_per_unit() as f32
}

/// The mean angle, in degrees over the frames and `joints` (by name), between the capture's
/// rotations and those of `features` put back onto `clip`'s rig from its first frame through
/// `binding`.
fn put_back_turn(clip: &Clip, features: &Features, binding: &Binding, joints: &[&str]) -> f32 {
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    let joints: Vec<usize> = joints.iter().map(|name| input.skeleton.find(name).unwrap()).collect();
    let back =
        clip::to_motion(&features.data, features.frame_time, features.placement, &Target::of(&clip.source, binding))
            .unwrap();
    let frames = back.frames().min(input.frames());
    let sum: f32 = (0..frames)
        .flat_map(|k| joints.iter().map(move |&j| (k, j)))
        .map(|(k, j)| input.pose(k).rotations[j].angle_between(back.pose(k).rotations[j]))
        .sum();
    (sum / (frames * joints.len()).max(1) as f32).to_degrees()
}

/// A fresh folder of its own for each call: tests run in parallel, and several build the same
/// synthetic rig (a shared folder, emptied by each, lost one test's files to another's).
fn scratch(name: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("manifold-automap-{}-{name}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn rigs_of_every_convention_map_themselves_and_keep_the_features() {
    let test = "automap::rigs_of_every_convention_map_themselves_and_keep_the_features";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("rigs");
    let original = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    assert_eq!(original.binding.map.name, "bandai");
    let want = original.features(Quirks::Corrected);
    let source = bvh::read(&path).unwrap();
    for (name, rig) in rigs(&source) {
        let written = rig.write(&dir, name);
        let clip = Clip::load(&written, &SkeletonChoice::Auto, 60.0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let found = clip.binding.found.as_ref().unwrap_or_else(|| panic!("{name}: mapped by a built-in map"));
        eprintln!("{name}:\n{}", found.describe());
        let (up, unit) = match name {
            "smpl" | "smpl-24" | "smpl-x" | "rigify" => (Up::PosY, "metres"),
            "unreal" => (Up::PosZ, "centimetres"),
            "biped" => (Up::PosZ, "inches"),
            _ => (Up::PosY, "centimetres"),
        };
        assert_eq!((found.map.up, found.unit), (up, unit), "{name}: up axis and unit");
        assert!((60.0..110.0).contains(&found.leg_cm), "{name}: leg {} cm", found.leg_cm);
        assert!(found.confidence >= 0.8, "{name}: confidence {}", found.confidence);
        if name == "poser-end-joint" {
            let head = &found.map.sources[joint::NECK]; // the canonical head, after Neck1
            assert_eq!(head, &Source::Joint("neck_End".into()), "{name}: the head is the neck's end joint");
        }
        if name == "foot-end-joints" {
            assert_eq!(found.map.sources[4], Source::Joint("LeftFoot_End".into()), "{name}: the toe is the end joint");
        }
        if name == "smpl" {
            assert_eq!(
                found.map.sources[4],
                Source::EndSite("L_Ankle".into()),
                "{name}: the toe is the ankle's End Site"
            );
            assert_eq!(found.bases[4], Basis::Derived);
        }
        if name == "poser" {
            let head = &found.map.sources[joint::NECK]; // the canonical head, after Neck1
            assert_eq!(head, &Source::EndSite("neck".into()), "{name}: the head is the neck's End Site");
            assert_eq!(found.map.sources[joint::NECK - 1], Source::Joint("neck".into()), "{name}: the neck");
        }
        let got = clip.features(Quirks::Corrected);
        assert_eq!(got.frames(), want.frames(), "{name}: frames");
        // The map as `joint-map` writes it reads back, and a user who keeps it gets the same clip.
        let kept =
            manifold_motion::retarget::JointMap::parse_toml(&found.map.to_toml(), Path::new("kept.toml")).unwrap();
        assert_eq!((&kept.sources, kept.up), (&found.map.sources, found.map.up), "{name}: the TOML round trip");
        let again = Clip::load(&written, &SkeletonChoice::Map(kept), 60.0).unwrap().features(Quirks::Corrected);
        assert!(again.data == got.data, "{name}: the kept map reads other features");
        let worst = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 2e-3, "{name}: features differ by up to {worst}");

        // Back onto the rig itself by IK, in the file's own axes and unit (the rig without a rest
        // pose takes its bones from its first frame's position channels).
        let motion =
            clip::to_motion(&got.data, got.frame_time, got.placement, &Target::of(&clip.source, &clip.binding))
                .unwrap();
        let input = manifold_motion::resample::resample(&clip.source, 60.0);
        let frames = got.frames().min(input.frames());
        let mean_cm = round_trip(&clip.binding, &input, &motion, frames) * found.map.unit_cm;
        eprintln!("{name}: round trip {mean_cm:.4} cm");
        assert!(mean_cm < 0.5, "{name}: round trip {mean_cm} cm");
    }
}

#[test]
fn a_rig_made_for_motion_in_place_takes_motion_that_travels() {
    let test = "automap::a_rig_made_for_motion_in_place_takes_motion_that_travels";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("in-place");
    let source = bvh::read(&path).unwrap();
    let travelling =
        Clip::load(&poser_rig(Rebuild { motion: source.clone() }).write(&dir, "walk"), &SkeletonChoice::Auto, 60.0)
            .unwrap();
    let still = poser_rig(Rebuild { motion: source }).in_place();
    assert!(still.motion.skeleton.joints.iter().all(|j| !j.has_position()), "no joint keeps a position channel");
    let still = Clip::load(&still.write(&dir, "still"), &SkeletonChoice::Auto, 60.0).unwrap();
    assert_eq!(still.binding.indices, travelling.binding.indices, "the two rigs map alike");

    // The walk onto the rig that stands still: its root is given position channels to travel by.
    let f = travelling.features(Quirks::Corrected);
    let moved =
        clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&still.source, &still.binding)).unwrap();
    let root = &moved.skeleton.joints[0];
    assert_eq!(root.channels.iter().filter(|c| !c.is_rotation()).count(), 3, "the root takes position channels");
    assert_eq!(moved.skeleton.joints[1..], still.source.skeleton.joints[1..], "every other joint stays as it was");
    let written = dir.join("moved.bvh");
    bvh::write(&moved, &written).unwrap();
    let back = bvh::read(&written).unwrap();
    let input = manifold_motion::resample::resample(&travelling.source, 60.0);
    let frames = f.frames().min(input.frames());
    let cm = round_trip(&travelling.binding, &input, &back, frames) * travelling.binding.map.unit_cm;
    let travelled =
        (input.global_positions()[(frames - 1) * input.skeleton.len() + 1] - input.global_positions()[1]).length();
    eprintln!("a walk of {travelled:.0} cm onto a rig without position channels: round trip {cm:.4} cm");
    assert!(travelled > 100.0, "the walk travels ({travelled} cm)");
    assert!(cm < 0.5, "round trip {cm} cm");
}

#[test]
fn a_rig_that_keys_its_bones_and_holds_its_fingers_goes_back_as_it_was() {
    // SOMA's and Perception Neuron's files key every bone's length in position channels, apart
    // from the rest offsets, and carry fingers that no canonical joint places. IK starts from the
    // file's first frame, so the bones keep the keyed lengths and the fingers their pose: with the
    // rest pose instead, this rig came back 1.7 cm off on average, and its bent finger 5.8 cm off
    // in the first frame.
    let test = "automap::a_rig_that_keys_its_bones_and_holds_its_fingers_goes_back_as_it_was";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("keyed");
    let rig = soma_rig(Rebuild { motion: bvh::read(&path).unwrap() }).finger(
        "LeftHand",
        "LeftHandMiddle1",
        Quat::from_rotation_z(1.2) * Quat::from_rotation_x(-0.4),
    );
    let clip = Clip::load(&rig.write(&dir, "soma"), &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("mapped from the rig");
    let sources = &found.map.sources;
    assert_eq!(
        (&sources[joint::LEFT_UP_LEG - 1], &sources[joint::LEFT_UP_LEG]),
        (&Source::Joint("LeftLeg".into()), &Source::Joint("LeftShin".into())),
        "SOMA's LeftLeg hangs from the hips: it is the thigh"
    );
    let f = clip.features(Quirks::Corrected);
    let back = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&clip.source, &clip.binding)).unwrap();
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    let frames = f.frames().min(input.frames());
    let cm = round_trip(&clip.binding, &input, &back, frames) * found.map.unit_cm;
    // The finger hangs from a hand whose twist about the forearm no canonical joint gives (this
    // rig has no index finger), so after the first frame it goes where the solved twist takes it.
    let finger = input.skeleton.find("LeftHandMiddle1").unwrap();
    let (a, b) = (input.pose(0).positions[finger], back.pose(0).positions[finger]);
    let finger_cm = (a - b).length() * found.map.unit_cm as f32;
    eprintln!("keyed bones: round trip {cm:.4} cm; the bent finger {finger_cm:.4} cm off in the first frame");
    assert!(cm < 0.01, "round trip {cm} cm");
    assert!(finger_cm < 0.01, "the finger is {finger_cm} cm off");
}

#[test]
fn a_clip_changed_frame_for_frame_takes_its_fingers_prop_and_head_back_from_each_frame() {
    // A reconstruction, an edit or a style transfer of a clip goes back onto the clip's own rig, and
    // what no canonical joint places (a finger, a prop in the hand, the head's turn on the neck)
    // then follows the clip frame by frame. Held at the first frame, as it must be for a rig the
    // motion is not from, the sword stood still in the hand, its tip 51.6 cm off on average, the
    // waving finger's tip came back 6.3 cm off, and the head's twist drifted 11.4° off.
    let test = "automap::a_clip_changed_frame_for_frame_takes_its_fingers_prop_and_head_back_from_each_frame";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let base = Rebuild { motion: bvh::read(&path).unwrap() };
    let (hand, at) = (base.index("Hand_R"), base.motion.skeleton.len());
    let all = [Channel::PositionX, Channel::PositionY, Channel::PositionZ];
    let channels = [all.as_slice(), &[Channel::RotationZ, Channel::RotationX, Channel::RotationY]].concat();
    let grip = Vec3::new(-8.0, 0.0, 2.0);
    let sword =
        Joint { name: "Sword".into(), parent: Some(hand), offset: grip, channels, end_site: Some(Vec3::Y * 80.0) };
    let swing = move |f: usize| {
        let t = f as f32 * 0.15;
        (
            grip + Vec3::new(0.0, t.sin(), 0.0),
            Quat::from_rotation_x(0.8 * t.sin()) * Quat::from_rotation_z(0.3 * t.cos()),
        )
    };
    let rig = base.insert(at, sword, swing, &[]);
    let (hand, at) = (rig.index("Hand_L"), rig.motion.skeleton.len());
    let offset = Vec3::new(6.0, -1.0, 1.5);
    let rotations = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
    let finger = Joint {
        name: "LeftHandMiddle1".into(),
        parent: Some(hand),
        offset,
        channels: rotations,
        end_site: Some(Vec3::X * 8.0),
    };
    let rig = rig.insert(at, finger, move |f| (offset, Quat::from_rotation_z(0.9 * (f as f32 * 0.3).sin())), &[]);
    let clip = Clip::load(&rig.write(&scratch("following"), "sword"), &SkeletonChoice::Auto, 60.0).unwrap();
    let f = clip.features(Quirks::Corrected);
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    let frames = f.frames().min(input.frames());
    let tip = |m: &Motion, name: &str, frame: usize| {
        let j = m.skeleton.find(name).unwrap();
        let pose = m.pose(frame);
        pose.positions[j] + pose.rotations[j] * m.skeleton.joints[j].end_site.unwrap()
    };
    let off = |back: &Motion, name: &str| {
        let sum: f32 = (0..frames).map(|k| (tip(&input, name, k) - tip(back, name, k)).length()).sum();
        sum / frames as f32 * clip.binding.map.unit_cm as f32
    };
    let held = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&clip.source, &clip.binding)).unwrap();
    let target = Target::following(&clip.source, &clip.binding, 60.0);
    let followed = clip::to_motion(&f.data, f.frame_time, f.placement, &target).unwrap();
    let cm = round_trip(&clip.binding, &input, &followed, frames) * clip.binding.map.unit_cm;
    let [sword, finger] = ["Sword", "LeftHandMiddle1"].map(|name| (off(&held, name), off(&followed, name)));
    // The head is placed by its End Site, so its pointing is solved either way; its twist about
    // that bone no canonical joint gives.
    let head = input.skeleton.find("Head").unwrap();
    let turn = |back: &Motion| {
        let sum: f32 = (0..frames)
            .map(|k| input.pose(k).rotations[head].angle_between(back.pose(k).rotations[head]).to_degrees())
            .sum();
        sum / frames as f32
    };
    let twist = (turn(&held), turn(&followed));
    eprintln!(
        "held at the first frame → following each frame: sword's tip {sword:.3?} cm, finger's {finger:.3?} cm, head's turn {twist:.3?}°; round trip {cm:.4} cm"
    );
    for (name, (held, followed)) in [("sword's tip", sword), ("finger's tip", finger)] {
        assert!(followed < 0.05, "the {name} is {followed} cm off, following the clip");
        assert!(held > 1.0, "held at the first frame, the {name} is only {held} cm off: the test moves nothing");
    }
    assert!(twist.1 < 0.05, "the head is turned {}° off, following the clip", twist.1);
    assert!(twist.0 > 1.0, "held at the first frame, the head is only {}° off: the test moves nothing", twist.0);
    assert!(cm < 0.05, "round trip {cm} cm");

    // Followed for the first half only, as `blend` follows clip A until B comes in: the sword
    // swings with the clip to there, then holds the last frame followed.
    let half = frames / 2;
    let target = Target::following_for(&clip.source, &clip.binding, 60.0, half);
    let part = clip::to_motion(&f.data, f.frame_time, f.placement, &target).unwrap();
    let j = input.skeleton.find("Sword").unwrap();
    let angle = |k: usize, from: usize| part.local_rotations(k)[j].angle_between(input.local_rotations(from)[j]);
    let early = (0..half).map(|k| angle(k, k)).fold(0.0, f32::max);
    let late = (half..frames).map(|k| angle(k, half - 1)).fold(0.0, f32::max);
    let moving = (half..frames).map(|k| angle(k, k)).fold(0.0, f32::max);
    eprintln!("followed for {half} of {frames} frames: the sword within {early:.2e} rad, then held within {late:.2e}");
    assert!(early < 2e-3 && late < 2e-3, "the sword follows to frame {half} within {early} and holds within {late}");
    assert!(moving > 0.1, "the sword would have swung by {moving} rad after frame {half}: the test holds nothing");
}

#[test]
fn a_rig_whose_feet_and_neck_end_bare_gets_toes_that_turn_with_its_feet_and_a_head_derived() {
    // Some writers leave a leaf joint with neither a child nor an End Site, or with a zero-length
    // end joint. A foot that ends so has no toe to read, and a neck that ends so no head: both are
    // derived (the canonical foot from
    // the ankle, facing where the hips face; the neck extended along chest→neck), where before the
    // rig could not be mapped, and its template could not be finished. Built from a real walk by
    // taking the toes and the head out and leaving their parents bare.
    let test = "automap::a_rig_whose_feet_and_neck_end_bare_gets_toes_that_turn_with_its_feet_and_a_head_derived";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let original = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let mut bare = Rebuild { motion: bvh::read(&path).unwrap() }.without("Toes_L").without("Toes_R").without("Head");
    for name in ["Foot_L", "Foot_R", "Neck"] {
        let j = bare.index(name);
        bare.motion.skeleton.joints[j].end_site = None;
    }
    // The right foot ends in a zero-length end joint instead, as some writers put below a leaf:
    // it is no toe.
    let (foot, at) = (bare.index("Foot_R"), bare.motion.skeleton.len());
    let channels = vec![Channel::RotationZ, Channel::RotationX, Channel::RotationY];
    let marker = Joint {
        name: "Foot_R_End".into(),
        parent: Some(foot),
        offset: Vec3::ZERO,
        channels,
        end_site: Some(Vec3::ZERO),
    };
    let bare = bare.insert(at, marker, |_| (Vec3::ZERO, Quat::IDENTITY), &[]);
    let written = bare.write(&scratch("bare"), "bare");
    let clip = Clip::load(&written, &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("no built-in map has this rig");
    eprintln!("{}", found.describe());
    for j in [joint::LEFT_TOE, joint::RIGHT_TOE, joint::NECK + 1] {
        assert_eq!(found.map.sources[j - 1], Source::Extend, "{}", found.describe());
    }
    assert_eq!(found.map.sources[joint::NECK - 1], Source::Joint("Neck".into()));
    // The template says so, and reads back as the same map.
    let toml = found.map.to_toml();
    assert!(toml.contains("# LeftToeBase: derived") && toml.contains("# Head: derived"), "{toml}");
    let map_path = scratch("bare-map").join("bare.toml");
    std::fs::write(&map_path, &toml).unwrap();
    let again = manifold_motion::retarget::JointMap::from_toml(&map_path).unwrap();
    assert_eq!(again.sources, found.map.sources);
    // A map that leaves out the neck too reads: both are then derived from the chest.
    let neither = toml.lines().filter(|l| !l.starts_with("Neck1 =")).collect::<Vec<_>>().join("\n");
    std::fs::write(&map_path, neither).unwrap();
    let both = manifold_motion::retarget::JointMap::from_toml(&map_path).unwrap();
    assert_eq!(both.sources[joint::NECK - 1], Source::Extend);

    // Where the derived joints fall against the real ones, and what the features keep.
    let (want, got) = (original.features(Quirks::Corrected), clip.features(Quirks::Corrected));
    let off = |j: usize| offset_cm(&want, &clip, &got, j);
    let frames = want.frames();
    let (toes, head) = ((off(joint::LEFT_TOE) + off(joint::RIGHT_TOE)) * 0.5, off(joint::NECK + 1));
    let contacts = manifold_motion::layout::CONTACTS;
    let channels = manifold_motion::layout::CHANNELS;
    let agree = (0..frames)
        .flat_map(|f| contacts.clone().map(move |c| f * channels + c))
        .filter(|&i| (want.data[i] > 0.5) == (got.data[i] > 0.5))
        .count() as f32
        / (frames * contacts.len()) as f32;
    let error = round_trip_of(&clip);
    eprintln!(
        "derived against the real joints: toes {toes:.1} cm, head {head:.1} cm off on average; contacts agree on {:.1} % of frames; round trip {error:.4} cm",
        100.0 * agree
    );
    assert!(toes < 7.0, "the derived toes are {toes} cm from the real ones");
    assert!(head < 5.0, "the derived head is {head} cm from the real one");
    assert!(agree > 0.95, "the contacts agree on only {agree} of frames");
    assert!(error < 0.05, "round trip {error} cm");
    assert!(got.data.iter().all(|v| v.is_finite()));

    // The way back: the bare clip's features put back onto its rig from its first frame. The
    // derived toe sits in the foot's frame, so IK turns each foot to reach it as the capture's foot
    // turns; with the toe left flat (as before) nothing below the foot is placed, and each foot
    // keeps its first frame's turn against the shin.
    let mut flat = clip.binding.clone();
    for toe in [joint::LEFT_TOE, joint::RIGHT_TOE] {
        assert!(flat.derived_sites[toe].is_some(), "the {} is not placed in the foot's frame", NAMES[toe]);
        (flat.derived_sites[toe], flat.end_sites[toe]) = (None, None);
    }
    let turn = |binding: &Binding| put_back_turn(&clip, &got, binding, &["Foot_L", "Foot_R"]);
    let (turned, held) = (turn(&clip.binding), turn(&flat));
    eprintln!("the feet put back from the capture's features: {turned:.1}° off the capture's (held flat: {held:.1}°)");
    assert!(turned < 0.5 * held, "the feet are {turned}° off the capture's, held {held}°");
    assert!(turned < 10.0, "the feet are {turned}° off the capture's");
}

#[test]
fn a_rig_whose_spine_ends_at_the_arms_gets_a_neck_and_head_that_turn_with_its_chest() {
    // A rig with no neck and no head, its spine ending at the joint the arms leave (an OpenSim-style
    // torso): before, it could not be mapped. Built from a real walk by taking the neck and the head
    // out, leaving the chest with the shoulders alone.
    let test = "automap::a_rig_whose_spine_ends_at_the_arms_gets_a_neck_and_head_that_turn_with_its_chest";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let original = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let mut headless = Rebuild { motion: bvh::read(&path).unwrap() }.without("Head").without("Neck");
    let chest = headless.index("Chest");
    headless.motion.skeleton.joints[chest].end_site = None;
    let clip = Clip::load(&headless.write(&scratch("headless"), "torso"), &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("no built-in map has this rig");
    eprintln!("{}", found.describe());
    assert_eq!(found.map.sources[joint::NECK - 2], Source::Joint("Chest".into()), "{}", found.describe());
    for j in [joint::NECK, joint::NECK + 1] {
        assert_eq!(found.map.sources[j - 1], Source::Extend, "{}", found.describe());
    }
    let head = joint::NECK + 1;
    assert!(clip.binding.derived_sites[head].is_some(), "the head is not placed in the chest's frame");
    let toml = found.map.to_toml();
    assert!(toml.contains("# Neck1: derived") && toml.contains("# Head: derived"), "{toml}");

    // Where the derived neck and head fall against the real ones, and the round trip.
    let (want, got) = (original.features(Quirks::Corrected), clip.features(Quirks::Corrected));
    let (neck, top) = (offset_cm(&want, &clip, &got, joint::NECK), offset_cm(&want, &clip, &got, head));
    let error = round_trip_of(&clip);
    eprintln!(
        "derived against the real joints: neck {neck:.1} cm, head {top:.1} cm off on average; round trip {error:.4} cm"
    );
    assert!(neck < 8.0 && top < 6.0, "the derived neck is {neck} cm and the head {top} cm from the real ones");
    assert!(error < 0.05, "round trip {error} cm");
    assert!(got.data.iter().all(|v| v.is_finite()));

    // The way back from the first frame: IK turns the chest to reach the head as the capture's
    // chest turns. Without the head nothing above the shoulders is placed.
    let mut bare = clip.binding.clone();
    (bare.derived_sites[head], bare.end_sites[head]) = (None, None);
    let (placed, unplaced) =
        (put_back_turn(&clip, &got, &clip.binding, &["Chest"]), put_back_turn(&clip, &got, &bare, &["Chest"]));
    eprintln!(
        "the chest put back from the capture's features: {placed:.1}° off the capture's (no head placed: {unplaced:.1}°)"
    );
    assert!(placed < unplaced, "the chest is {placed}° off the capture's, {unplaced}° with no head placed");
}

#[test]
fn a_rig_whose_head_sits_on_the_chest_gets_a_neck_between() {
    // The Emotional Body Motion captures (PyMO's `AV_8Walk_Meredith_HVHA_Rep1.bvh`): `Spine` carries
    // the head and both shoulders; there is no chest or neck joint. Built from a real walk by taking
    // the Bandai rig's chest and neck out.
    let test = "automap::a_rig_whose_head_sits_on_the_chest_gets_a_neck_between";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("no-neck");
    let original = bvh::read(&path).unwrap();
    let short = Rebuild { motion: original.clone() }.merged("Neck").merged("Chest");
    let head = |m: &Motion| m.global_positions()[m.skeleton.find("Head").unwrap()];
    let shift = (head(&short.motion) - head(&original)).length();
    assert!(shift < 1e-3, "taking joints out moved the head by {shift}");
    let clip = Clip::load(&short.write(&dir, "emotional"), &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("no built-in map has this rig");
    eprintln!("{}", found.describe());
    assert_eq!(found.map.sources[joint::NECK - 1], Source::Extend, "the neck is derived");
    assert_eq!(found.map.sources[joint::NECK - 2], Source::Joint("Spine".into()), "the chest is the spine");
    assert_eq!(found.map.sources[joint::NECK], Source::Joint("Head".into()));
    let f = clip.features(Quirks::Corrected);
    let world = clip::world_positions(&f);
    let (chest, neck, head) = (world[joint::NECK - 1], world[joint::NECK], world[joint::NECK + 1]);
    let off_line = (neck - chest).cross((head - chest).normalize()).length();
    assert!(off_line < 1e-3 && (neck - chest).dot(head - neck) > 0.0, "the neck lies between the chest and the head");
    let cm = round_trip_of(&clip);
    eprintln!("no neck: round trip {cm:.4} cm");
    assert!(cm < 0.5, "round trip {cm} cm");
}

/// orangeduck's Geno (GenoView's `Geno_bind.bvh`): CMU's names, `Neck1` and `LeftHandIndex1`
/// among them, on a rig in centimetres with four spine joints, and zero-length end joints beside the
/// limbs (`LeftUpLegEnd` under the shin, `LeftLegEnd` under the foot, `LeftArmEnd`, `LeftForeArmEnd`).
fn geno_rig(base: Rebuild) -> Rebuild {
    let mut rig = rename(
        base,
        sided(
            ["{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase", "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[("joint_Root", "Root"), ("Spine", "Spine"), ("Chest", "Spine3"), ("Neck", "Neck"), ("Head", "Head")],
    )
    .between("Spine3", "Spine1")
    .between("Spine3", "Spine2")
    .between("Head", "Neck1")
    .leaf("Head", "HeadEnd");
    for side in ["Left", "Right"] {
        rig = rig
            .leaf(&format!("{side}Hand"), &format!("{side}HandIndex1"))
            .leaf(&format!("{side}Leg"), &format!("{side}UpLegEnd"))
            .leaf(&format!("{side}Foot"), &format!("{side}LegEnd"))
            .leaf(&format!("{side}ForeArm"), &format!("{side}ArmEnd"))
            .leaf(&format!("{side}Hand"), &format!("{side}ForeArmEnd"));
    }
    rig
}

#[test]
fn a_rig_with_cmus_names_in_centimetres_is_mapped_from_itself() {
    // Every name the built-in CMU map wants is there, so before this test the map was taken on names
    // alone: its unit (1/0.45 in) made the leg over 4 m long, and its chest was `Spine1`, the second
    // of four spine joints, 23 cm below where the arms leave the spine in Geno's own file.
    let test = "automap::a_rig_with_cmus_names_in_centimetres_is_mapped_from_itself";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("geno");
    let rig = geno_rig(Rebuild { motion: bvh::read(&path).unwrap() });
    let cmu = manifold_motion::retarget::JointMap::cmu();
    assert!(cmu.bind_motion(&rig.motion, Path::new("geno.bvh")).is_ok(), "the rig has CMU's names");
    assert!(manifold_motion::retarget::detect(&rig.motion).is_none(), "but not CMU's unit");
    let clip = Clip::load(&rig.write(&dir, "geno"), &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("mapped from the rig, not by CMU's names");
    eprintln!("{}", found.describe());
    assert_eq!(found.unit, "centimetres");
    assert!((60.0..110.0).contains(&found.leg_cm), "leg {} cm", found.leg_cm);
    assert_eq!(found.map.sources[joint::NECK - 2], Source::Joint("Spine3".into()), "the chest is where the arms leave");
    assert_eq!(found.map.sources[joint::NECK - 1], Source::Joint("Neck1".into()));
    let cm = round_trip_of(&clip);
    eprintln!("geno: round trip {cm:.4} cm");
    assert!(cm < 0.5, "round trip {cm} cm");

    // A CMU clip is still read by the built-in map, in CMU units.
    let Some(cmu) = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh") else { return };
    let clip = Clip::load(&cmu, &SkeletonChoice::Auto, 60.0).unwrap();
    assert!(clip.binding.found.is_none() && clip.binding.map.name == "cmu", "{}", clip.binding.map.name);
}

#[test]
fn rigs_with_a_spine_or_neck_joint_fewer_map_themselves() {
    // Two conventions whose rigs have fewer joints than the capture, so their features cannot equal
    // its own: Biovision's example file (`Hips`, `Chest`, `LeftCollar`, `LeftUpArm`, `LeftLowArm`,
    // `LeftUpLeg`, `LeftLowLeg`; no spine joint below the chest, no toes), and the rig whose joints are
    // named for the bones they join (`RootJoint` the hips, `pelvis_lowerback`, `lowerback_torso`,
    // `torso_head` the head with no neck; `lHip`, `lShoulder` the upper arm, `lTorso_Clavicle`).
    let test = "automap::rigs_with_a_spine_or_neck_joint_fewer_map_themselves";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let dir = scratch("fewer");
    let base = || Rebuild { motion: bvh::read(&path).unwrap() };
    let biovision = rename(
        base(),
        sided(
            ["{s}UpLeg", "{s}LowLeg", "{s}Foot", "{s}Toes", "{s}Collar", "{s}UpArm", "{s}LowArm", "{s}Hand"],
            "Left",
            "Right",
        ),
        &[("joint_Root", "Root"), ("Chest", "Chest"), ("Neck", "Neck"), ("Head", "Head")],
    )
    .merged("Spine")
    .without("LeftToes")
    .without("RightToes");
    let games = rename(
        base(),
        sided(
            [
                "{s}Hip",
                "{s}Knee",
                "{s}Ankle",
                "{s}ToeJoint",
                "{s}Torso_Clavicle",
                "{s}Shoulder",
                "{s}Elbow",
                "{s}Wrist",
            ],
            "l",
            "r",
        ),
        &[
            ("joint_Root", "Reference"),
            ("Hips", "RootJoint"),
            ("Spine", "pelvis_lowerback"),
            ("Chest", "lowerback_torso"),
            ("Head", "torso_head"),
        ],
    )
    .merged("Neck");
    let joint = |name: &str| Source::Joint(name.into());
    let cases = [
        (
            "biovision",
            biovision,
            [joint("Hips"), joint("LeftUpArm"), joint("LeftLowArm"), joint("Chest"), joint("Neck")],
        ),
        (
            "games",
            games,
            [joint("RootJoint"), joint("lShoulder"), joint("lElbow"), joint("lowerback_torso"), Source::Extend],
        ),
    ];
    for (name, rig, [hips, upper, forearm, chest, neck]) in cases {
        let clip =
            Clip::load(&rig.write(&dir, name), &SkeletonChoice::Auto, 60.0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let found = clip.binding.found.as_ref().expect("no built-in map has this rig");
        eprintln!("{name}:\n{}", found.describe());
        let s = &found.map.sources;
        assert_eq!(
            (&s[joint::HIPS - 1], &s[joint::LEFT_ARM - 1], &s[joint::LEFT_ARM]),
            (&hips, &upper, &forearm),
            "{name}"
        );
        assert_eq!((&s[joint::NECK - 2], &s[joint::NECK - 1]), (&chest, &neck), "{name}: the chest and the neck");
        assert_eq!(found.unit, "centimetres", "{name}");
        let cm = round_trip_of(&clip);
        eprintln!("{name}: round trip {cm:.4} cm");
        assert!(cm < 0.5, "{name}: round trip {cm} cm");
    }
}

#[test]
fn a_rig_that_cannot_be_settled_names_the_candidates() {
    let test = "automap::a_rig_that_cannot_be_settled_names_the_candidates";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk_normal_001.bvh") else { return };
    let source = bvh::read(&path).unwrap();
    // Two left shins at the same depth.
    let rig = Rebuild { motion: source.clone() }.rename(&[("Hips", "pelvis")]).leaf("UpperLeg_L", "LowerLeg2_L");
    let e = automap::find(&rig.motion).unwrap_err();
    assert!(e.problem.contains("`LowerLeg_L`") && e.problem.contains("`LowerLeg2_L`"), "{}", e.problem);
    // Nothing was settled, so every joint is left to fill; a file name with a newline stays in its
    // comment instead of adding a key.
    let template = e.template("rig\nHips = \"pelvis\"\n.bvh");
    assert!(template.contains("\nHips = \"\"\n") && template.contains("\nLeftLeg = \"\"\n"), "{template}");
    assert_eq!(template.lines().filter(|l| l.starts_with("Hips")).count(), 1, "{template}");
    // A rig with no head is refused by name.
    let rig = Rebuild { motion: source }.rename(&[("Head", "joint_12"), ("Hips", "pelvis")]);
    let e = automap::find(&rig.motion).unwrap_err();
    assert!(e.problem.contains("no head"), "{}", e.problem);
}

/// A synthetic walk put onto the canonical skeleton, then renamed as Mixamo names it (no shared
/// data, so it runs on a fresh clone), and the features of that rig under its canonical names.
fn synthetic_mixamo() -> (Motion, manifold_motion::features::Features) {
    let (mut motion, want) = synthetic_canonical();
    for j in &mut motion.skeleton.joints {
        let name = match j.name.as_str() {
            "Neck1" => "Neck".to_string(),
            other => other.to_string(),
        };
        j.name = format!("mixamorig:{name}");
    }
    (motion, want)
}

/// A synthetic walk on the canonical skeleton under its own names, and its features.
fn synthetic_canonical() -> (Motion, manifold_motion::features::Features) {
    use manifold_motion::{features, synth};
    let walk = synth::walk(synth::Gait { seconds: 2.0, ..synth::Gait::walk(20.0, 0.3) });
    let walked = features::extract(&walk.motion, Quirks::Corrected);
    let motion = clip::to_motion(&walked.data, walked.frame_time, walked.placement, &Target::canonical()).unwrap();
    // The features of the rig under its canonical names, which the built-in CMU map reads.
    let path = Rebuild { motion: motion.clone() }.write(&scratch("synthetic-canonical"), "canonical");
    let canonical = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    assert_eq!(canonical.binding.map.name, "cmu");
    let want = canonical.features(Quirks::Corrected);
    (motion, want)
}

#[test]
fn numbered_fingers_in_decimetres_as_makehuman_writes_them() {
    // MakeHuman's BVH export: CMU's names for the body, the fingers numbered from the thumb
    // (`finger1-1.L` to `finger5-1.L`, the index second), in decimetres (a leg of 8 units). The
    // longer fingers come first on the branch count, so a guess by size would take the middle one.
    let (motion, want) = synthetic_canonical();
    let mut rig = Rebuild { motion }.rename(&[("LeftHandIndex1", "finger2-1.L"), ("RightHandIndex1", "finger2-1.R")]);
    for side in ["L", "R"] {
        let hand = if side == "L" { "LeftHand" } else { "RightHand" };
        for finger in ["finger1-1", "finger3-1", "finger4-1", "finger5-1"] {
            rig = rig.leaf(hand, &format!("{finger}.{side}"));
        }
        rig = rig.leaf(&format!("finger3-1.{side}"), &format!("finger3-2.{side}"));
    }
    let rig = rig.scaled(8.0 / manifold_motion::canonical::leg_length());
    let clip = Clip::load(&rig.write(&scratch("makehuman"), "makehuman"), &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("no built-in map has these names");
    assert_eq!(found.map.sources[joint::LEFT_HAND_INDEX - 1], Source::Joint("finger2-1.L".into()));
    assert_eq!(found.map.sources[joint::RIGHT_HAND_INDEX - 1], Source::Joint("finger2-1.R".into()));
    assert_eq!(found.unit, "decimetres", "{}", found.describe());
    let got = clip.features(Quirks::Corrected);
    let worst = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "features differ by up to {worst}");
}

#[test]
fn a_synthetic_rig_maps_itself_without_shared_data() {
    let (motion, want) = synthetic_mixamo();
    let dir = scratch("synthetic");
    let path = Rebuild { motion: motion.clone() }.write(&dir, "mixamo");
    let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("no built-in map has these names");
    assert_eq!(found.map.sources[0], Source::Joint("mixamorig:Hips".into()));
    assert_eq!(found.map.sources[16], Source::Joint("mixamorig:LeftHandIndex1".into()));
    // The map it found, given by hand, reads the same; and the features are the walk's own.
    let given = Clip::load(&path, &SkeletonChoice::Map(found.map.clone()), 60.0).unwrap().features(Quirks::Corrected);
    let got = clip.features(Quirks::Corrected);
    assert!(given.data == got.data, "the found map read as a given map gives other features");
    assert_eq!(got.frames(), want.frames());
    assert!(got.data == want.data, "the features differ from those of the rig under its canonical names");
    // Z up and in metres, it finds both.
    let turned =
        Rebuild { motion: clip.source.clone() }.scaled(0.01).turned(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2));
    let path = turned.write(&dir, "mixamo-z-up");
    let again = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let found = again.binding.found.as_ref().unwrap();
    assert_eq!((found.map.up, found.unit), (Up::PosZ, "metres"));
    let (a, b) = (again.features(Quirks::Corrected), clip.features(Quirks::Corrected));
    let worst = a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "features differ by up to {worst}");
}

#[test]
fn mutated_rigs_never_panic_the_mapper() {
    let (motion, _) = synthetic_mixamo();
    let mut short = motion.clone();
    short.translations.truncate(3 * short.skeleton.len());
    short.rotations.truncate(3 * short.skeleton.len());
    let text = bvh::to_string(&short);
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let alphabet = b" \t\n{}-.0123456789LRlr_:JOINTEndSiteHipsLegArmFootHandHeadNeckSpine";
    let own = automap::find(&short).unwrap().map.bind(&short.skeleton, Path::new("short.bvh")).unwrap();
    let (mut parsed, mut mapped, mut onto) = (0, 0, 0);
    for _ in 0..3000 {
        let mut bytes = text.as_bytes().to_vec();
        for _ in 0..1 + next() % 6 {
            let at = (next() as usize) % bytes.len().max(1);
            match next() % 3 {
                0 => bytes[at] = alphabet[(next() as usize) % alphabet.len()],
                1 => {
                    bytes.remove(at);
                }
                _ => bytes.insert(at, alphabet[(next() as usize) % alphabet.len()]),
            }
        }
        let Ok(m) = bvh::parse(&String::from_utf8_lossy(&bytes), Path::new("mutated.bvh")) else { continue };
        parsed += 1;
        if let Ok(found) = automap::find(&m) {
            mapped += 1;
            let Ok(binding) = found.map.bind(&m.skeleton, Path::new("mutated.bvh")) else { continue };
            // Onto the mutated rig and from it: their rests are compared and turned between.
            let (_, there) = Target::onto(&m, &binding, &short, &own, 60.0);
            let (_, back) = Target::onto(&short, &own, &m, &binding, 60.0);
            onto += usize::from(there == clip::Onto::Rests && back == clip::Onto::Rests);
        }
    }
    eprintln!("{parsed} mutations parsed, {mapped} mapped, {onto} turned from their rests both ways");
    assert!(parsed > 200 && mapped > 100, "the mutations reach the mapper: {parsed} parsed, {mapped} mapped");
    assert!(onto > 20, "the mutations reach the rests' turns: {onto} of {mapped}");
}

#[test]
fn another_labs_captures_map_themselves_and_round_trip() {
    let test = "automap::another_labs_captures_map_themselves_and_round_trip";
    let Some(dir) = shared::shared_dir(test, "data/cmu-daz") else { return };
    let files = shared::bvh_files(&dir);
    assert_eq!(files.len(), 40, "{}", dir.display());
    let (mut worst, mut feet, mut legs, mut arms, mut heads, mut hands, mut jump) =
        (0.0f64, Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), 0.0f32);
    for path in &files {
        let clip = Clip::load(path, &SkeletonChoice::Auto, 60.0).unwrap_or_else(|e| panic!("{e}"));
        let found = clip.binding.found.as_ref().unwrap_or_else(|| panic!("{}: a built-in map?", path.display()));
        assert!(found.confidence >= 0.8, "{}: confidence {}\n{}", path.display(), found.confidence, found.describe());
        assert!((70.0..100.0).contains(&found.leg_cm), "{}: {}", path.display(), found.describe());
        let f = clip.features(Quirks::Corrected);
        let back =
            clip::to_motion(&f.data, f.frame_time, f.placement, &Target::of(&clip.source, &clip.binding)).unwrap();
        let input = manifold_motion::resample::resample(&clip.source, 60.0);
        let frames = f.frames().min(input.frames());
        worst = worst.max(round_trip(&clip.binding, &input, &back, frames) * found.map.unit_cm);
        // On the DAZ rig the toes are the feet's End Sites: the one point each foot places. Put back
        // from the first frame, the feet turn as the capture's only if the least turn onto that
        // point starts from the first frame each frame; from the frame before, their twist about
        // the foot drifted (7.4° and 8.7° on average over the 38 clips, against 3.1° and 3.2°;
        // 2.6° and 2.5° with the legs above them turned so too).
        let off = |j: usize| {
            let sum: f32 = (0..frames)
                .map(|k| input.pose(k).rotations[j].angle_between(back.pose(k).rotations[j]).to_degrees())
                .sum();
            sum / frames as f32
        };
        for toe in [joint::LEFT_TOE, joint::RIGHT_TOE] {
            if let Some(foot) = clip.binding.end_sites[toe] {
                feet.push(off(foot));
            }
        }
        // A thigh and a shin each place one joint too, and turned from the frame before their
        // twist drifted (10.6–11.3° and 7.9–9.5° on average), against 5.4–6.9° and 6.0–7.0° from
        // the first frame; 2.6° and 3.3° with each thigh twisted to bend the knee in its targets'
        // plane, and 1.9° and 2.7° with the knee of a leg straight in the first frame taken to
        // bend backwards.
        for c in [joint::LEFT_UP_LEG, joint::LEFT_LEG, joint::RIGHT_UP_LEG, joint::RIGHT_LEG] {
            legs.push(off(clip.binding.indices[c].unwrap()));
        }
        // An upper arm too, carried from the frame before: 32.0° off, its forearm 18.8°; 9.6° and
        // 7.5° with the elbow bent in its targets' plane.
        for c in [joint::LEFT_ARM, joint::LEFT_FORE_ARM, joint::RIGHT_ARM, joint::RIGHT_FORE_ARM] {
            arms.push(off(clip.binding.indices[c].unwrap()));
        }
        // The DAZ head has nothing placed below it, so IK leaves its turn open and it held the first
        // frame's: 27.9° off the capture's. `retarget --onto FILE` carries the input's turn there
        // (3.0°), and the neck's twist about the bone to the head (0.0°). A forearm's twist is
        // open too, and the hand's turn with it: 7.5° and 11.5°; 0.0° and 0.2° carried.
        let mut carried = back.clone();
        clip::carry_open_turns(&mut carried, &clip.binding, &input, &clip.binding);
        let carried_off = |j: usize| {
            let sum: f32 = (0..frames)
                .map(|k| input.pose(k).rotations[j].angle_between(carried.pose(k).rotations[j]).to_degrees())
                .sum();
            sum / frames as f32
        };
        heads.push(carried_off(clip.binding.indices[joint::NECK + 1].unwrap()));
        for c in [joint::LEFT_FORE_ARM, joint::LEFT_HAND, joint::RIGHT_FORE_ARM, joint::RIGHT_HAND] {
            hands.push(carried_off(clip.binding.indices[c].unwrap()));
        }
        // Turned from the first frame, a joint flips where its target nears the opposite of the
        // first frame's direction. `09_10`'s capture spins the right shin half a turn about itself
        // in frames 25–40, and the foot below it jumped 171° in one frame before IK handed over to
        // the frame before there; 94° now, as when it always turned from the frame before.
        for c in [joint::LEFT_LEG, joint::LEFT_FOOT, joint::RIGHT_LEG, joint::RIGHT_FOOT] {
            let j = clip.binding.indices[c].unwrap();
            for k in 1..frames {
                let ours = back.local_rotations(k)[j].angle_between(back.local_rotations(k - 1)[j]);
                let theirs = input.local_rotations(k)[j].angle_between(input.local_rotations(k - 1)[j]);
                jump = jump.max((ours - theirs).to_degrees());
            }
        }
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
    let (turn, leg, arm, head, hand) = (mean(&feet), mean(&legs), mean(&arms), mean(&heads), mean(&hands));
    eprintln!(
        "cmu-daz: 40 clips mapped, worst mean round trip {worst:.4} cm; put back from the first frame, {} feet whose toe is an End Site {turn:.1}° off the capture's, thighs and shins {leg:.1}°, upper arms and forearms {arm:.1}°, the head with its turn carried {head:.1}°, forearms and hands {hand:.1}°; the shins and feet turn at most {jump:.0}° more in a frame than the capture's",
        feet.len()
    );
    assert!(worst < 0.5, "round trip {worst} cm");
    assert_eq!(feet.len(), 76, "38 clips on the DAZ rig have their toes at the feet's End Sites");
    assert!(turn < 5.0, "the feet are put back {turn}° off the capture's");
    assert!(leg < 2.6, "the thighs and shins are put back {leg}° off the capture's");
    assert!(arm < 12.0, "the upper arms and forearms are put back {arm}° off the capture's");
    assert!(head < 1.5, "the heads, their turn carried, are put back {head}° off the capture's");
    assert!(hand < 2.0, "the forearms and hands, their twist carried, are put back {hand}° off the capture's");
    assert!(jump < 120.0, "a shin or foot flips: {jump}° more in one frame than the capture's");
}

#[test]
fn arms_straight_in_the_first_frame_bend_their_elbows_forward() {
    // Both arms hang straight in this wave's first frame, then go up and bend. Straight, they say
    // nothing of the elbow's hinge, and the hinge was taken where each first bent, from the twist
    // the arm had drifted to by then: put back from the first frame, the upper arms were 74.8° off
    // the capture's (76° and 67° whenever bent). A body standing at rest bends its elbows forward;
    // taking that as the hinge of an arm straight in the first frame, 14.2°.
    let test = "automap::arms_straight_in_the_first_frame_bend_their_elbows_forward";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_wave-both-hands_youthful_009.bvh") else {
        return;
    };
    let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let f = clip.features(Quirks::Corrected);
    let first = clip.source.pose(0);
    for (upper, fore, hand) in [("UpperArm_L", "LowerArm_L", "Hand_L"), ("UpperArm_R", "LowerArm_R", "Hand_R")] {
        let at = |name: &str| first.positions[clip.source.skeleton.find(name).unwrap()];
        let bend = (at(fore) - at(upper)).angle_between(at(hand) - at(fore)).to_degrees();
        assert!(bend < 5.0, "{upper}: bent {bend}° in the first frame; the test wants it straight");
    }
    let turn = put_back_turn(&clip, &f, &clip.binding, &["UpperArm_L", "UpperArm_R"]);
    eprintln!("{}: the upper arms put back {turn:.1}° off the capture's", path.display());
    assert!(turn < 25.0, "the upper arms are put back {turn}° off the capture's");
}

/// A Bandai-Namco walk, and the wave's file with other limbs (`other_proportions`): a clip and a
/// file of its rig to put it onto.
fn walk_and_wave(test: &str) -> Option<(Clip, Motion)> {
    let dir = shared::shared_dir(test, "data/bandai-namco-2")?;
    let clip = Clip::load(&dir.join("dataset-2_walk-turn-left_feminine_003.bvh"), &SkeletonChoice::Auto, 60.0).unwrap();
    let mut other = bvh::read(&dir.join("dataset-2_wave-both-hands_youthful_009.bvh")).unwrap();
    other_proportions(&mut other);
    Some((clip, other))
}

/// The mean angle, over the frames of both and every joint `clip`'s map places, between each
/// joint's rotation in the world in `back` and in `input` (the clip at the result's rate) turned by
/// `truth` (per joint: onto the rig `back` is on), in degrees.
fn off_the_capture(clip: &Clip, input: &Motion, back: &Motion, truth: &[Quat]) -> f32 {
    let frames = input.frames().min(back.frames());
    let joints: Vec<usize> = clip.binding.indices.iter().skip(1).flatten().copied().collect();
    let sum: f32 = (0..frames)
        .flat_map(|k| joints.iter().map(move |&j| (k, j)))
        .map(|(k, j)| (input.pose(k).rotations[j] * truth[j]).angle_between(back.pose(k).rotations[j]))
        .sum();
    (sum / (frames * joints.len()) as f32).to_degrees()
}

#[test]
fn a_clip_onto_another_file_of_its_rig_keeps_its_own_turns() {
    // `retarget --onto FILE`, where FILE is another performer's capture on the same rig: here the
    // next Bandai-Namco file with its arms' bones 10 % shorter and its legs' 10 % longer.
    let test = "automap::a_clip_onto_another_file_of_its_rig_keeps_its_own_turns";
    let Some((clip, other)) = walk_and_wave(test) else { return };
    let onto = Clip::from_motion(Path::new("other.bvh"), other, &SkeletonChoice::Auto, 60.0).unwrap();
    let hips = onto.binding.indices[joint::HIPS].unwrap();
    assert!(clip::same_rig(&onto.source.skeleton, &clip.source.skeleton, hips), "one rig, other bones and hips");
    // A rig whose bones point elsewhere at rest is another rig, whose rotations mean something else.
    let mut turned = onto.source.skeleton.clone();
    let elbow = turned.find("LowerArm_L").unwrap();
    turned.joints[elbow].offset = Quat::from_rotation_y(0.5) * turned.joints[elbow].offset;
    assert!(!clip::same_rig(&turned, &clip.source.skeleton, hips), "a forearm 29° off at rest");
    // Two characters of one rig family in their own namespaces, as Mixamo names a second one.
    let spaced = |space: &str| {
        let mut skeleton = onto.source.skeleton.clone();
        skeleton.joints.iter_mut().for_each(|j| j.name = format!("{space}{}", j.name));
        skeleton
    };
    assert!(clip::same_rig(&spaced("mixamorig:"), &spaced("mixamorig2:"), hips), "namespaces aside, one rig");
    let mut other_names = spaced("");
    other_names.joints[elbow].name = "LeftForeArm".into();
    assert!(!clip::same_rig(&other_names, &clip.source.skeleton, hips), "a joint of another name");
    let f = clip.features(Quirks::Corrected);
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    let truth = vec![Quat::IDENTITY; input.skeleton.len()];
    let off = |target: &Target, carry: bool| {
        let mut back = clip::to_motion(&f.data, f.frame_time, f.placement, target).unwrap();
        if carry {
            clip::carry_open_turns(&mut back, &onto.binding, &input, &clip.binding);
        }
        off_the_capture(&clip, &input, &back, &truth)
    };
    // From the other file's first frame, its forearms' twist and its hands' turn hold that frame's.
    let first = off(&Target::of(&onto.source, &onto.binding), true);
    let own = off(&Target::onto(&onto.source, &onto.binding, &clip.source, &clip.binding, 60.0).0, false);
    eprintln!(
        "every mapped joint {first:.1}° off the capture's from the other file's first frame, {own:.1}° from the input's"
    );
    assert!(
        own < 5.0 && first > 2.0 * own,
        "onto the rig from the input's frames {own}°, from the file's first {first}°"
    );
}

#[test]
fn a_clip_onto_another_rig_whose_rest_stands_alike_turns_from_its_rest() {
    // `retarget --onto FILE`, where FILE is of another rig whose rest pose stands as the input's:
    // here the next Bandai-Namco file under an exporter's prefix, so not one rig by name, with its
    // arms 60° lower at rest (an A-pose against the input's) and its limbs' bones other lengths.
    let test = "automap::a_clip_onto_another_rig_whose_rest_stands_alike_turns_from_its_rest";
    let Some((clip, mut other)) = walk_and_wave(test) else { return };
    let bound = Clip::from_motion(Path::new("other.bvh"), other.clone(), &SkeletonChoice::Auto, 60.0).unwrap();
    let truth = arms_lowered(&mut other, &bound.binding, 60.0);
    prefixed(&mut other);
    let onto = Clip::from_motion(Path::new("other.bvh"), other, &SkeletonChoice::Auto, 60.0).unwrap();
    let f = clip.features(Quirks::Corrected);
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    // Each mapped joint's turn in the world against the capture's, as the lowered arms hold it.
    let off = |back: &Motion| off_the_capture(&clip, &input, back, &truth);
    let back = |target: &Target| clip::to_motion(&f.data, f.frame_time, f.placement, target).unwrap();
    let (target, how) = Target::onto(&onto.source, &onto.binding, &clip.source, &clip.binding, 60.0);
    assert_eq!(how, clip::Onto::Rests, "another rig by name, whose rest stands as the input's");
    let rests = off(&back(&target));
    let mut first = back(&Target::of(&onto.source, &onto.binding));
    clip::carry_open_turns(&mut first, &onto.binding, &input, &clip.binding);
    let first = off(&first);
    eprintln!(
        "every mapped joint {first:.1}° off the capture's from the file's first frame, {rests:.1}° from the rests"
    );
    assert!(rests < 5.0 && first > 2.0 * rests, "from the rests {rests}°, from the file's first frame {first}°");
    // A rest whose torso stands otherwise (bent 69° forward at the spine) says nothing of the
    // input's turns.
    let mut bent = onto.source.clone();
    let rest = bent.skeleton.rest_positions();
    let index = |c: usize| onto.binding.indices[c].unwrap();
    let across = rest[index(joint::LEFT_UP_LEG)] - rest[index(joint::RIGHT_UP_LEG)];
    let turn = Quat::from_axis_angle(across.normalize(), 1.2);
    let spine = index(joint::SPINE);
    let above: Vec<usize> = (0..bent.skeleton.len()).filter(|&j| bent.skeleton.is_below(j, spine)).collect();
    for j in above {
        bent.skeleton.joints[j].offset = turn * bent.skeleton.joints[j].offset;
        bent.skeleton.joints[j].end_site = bent.skeleton.joints[j].end_site.map(|e| turn * e);
    }
    let (_, how) = Target::onto(&bent, &onto.binding, &clip.source, &clip.binding, 60.0);
    assert_eq!(how, clip::Onto::FirstFrame, "a torso bent 69° forward at rest");
}

#[test]
fn a_clip_too_short_at_the_model_rate_names_the_rate_that_reads_it() {
    // Two frames at 120 fps are one at 60: the error says which rate keeps two.
    let (mut motion, _) = synthetic_canonical();
    let n = motion.skeleton.len();
    motion.translations.truncate(2 * n);
    motion.rotations.truncate(2 * n);
    motion.frame_time = 1.0 / 120.0;
    let path = Rebuild { motion }.write(&scratch("short"), "short");
    let error = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap_err().to_string();
    assert!(error.contains("1 frame(s) at 60 fps") && error.contains("retarget --fps 120"), "{error}");
    assert_eq!(Clip::load(&path, &SkeletonChoice::Auto, 120.0).unwrap().canonical.frames(), 2);
}

#[test]
fn a_cmu_clip_under_its_asf_names_maps_itself_to_the_cmu_maps_features() {
    // The ASF-derived rig two cmu-daz clips come on: CMU's 31 joints one for one, `lhand` (CMU's
    // LeftFingerBase) where the wrist is and `lfingers` (LeftHandIndex1) past it. The index was
    // `lhand`, on the wrist: the hand had no direction.
    let test = "automap::a_cmu_clip_under_its_asf_names_maps_itself_to_the_cmu_maps_features";
    let Some(path) = shared::shared_file(test, "data/cmu-xia-sample/neutral_01_000.bvh") else { return };
    let original = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    assert_eq!(original.binding.map.name, "cmu");
    let want = original.features(Quirks::Corrected);
    let mut names = vec![
        ("Hips", "hip"),
        ("LowerBack", "lowerback"),
        ("Spine", "upperback"),
        ("Spine1", "thorax"),
        ("Neck", "lowerneck"),
        ("Neck1", "upperneck"),
        ("Head", "head"),
    ];
    let sided = [
        ("{S}HipJoint", "{s}hipjoint"),
        ("{Side}UpLeg", "{s}femur"),
        ("{Side}Leg", "{s}tibia"),
        ("{Side}Foot", "{s}foot"),
        ("{Side}ToeBase", "{s}toes"),
        ("{Side}Shoulder", "{s}clavicle"),
        ("{Side}Arm", "{s}humerus"),
        ("{Side}ForeArm", "{s}radius"),
        ("{Side}Hand", "{s}wrist"),
        ("{Side}FingerBase", "{s}hand"),
        ("{Side}HandIndex1", "{s}fingers"),
        ("{S}Thumb", "{s}thumb"),
    ];
    let owned: Vec<(String, String)> = sided
        .iter()
        .flat_map(|(from, to)| {
            [("Left", "L", "l"), ("Right", "R", "r")]
                .map(|(side, s, lower)| (from.replace("{Side}", side).replace("{S}", s), to.replace("{s}", lower)))
        })
        .collect();
    names.extend(owned.iter().map(|(a, b)| (a.as_str(), b.as_str())));
    let written = Rebuild { motion: bvh::read(&path).unwrap() }.rename(&names).write(&scratch("asf"), "asf");
    let clip = Clip::load(&written, &SkeletonChoice::Auto, 60.0).unwrap();
    let found = clip.binding.found.as_ref().expect("mapped from the rig");
    assert_eq!(found.map.sources[joint::LEFT_HAND_INDEX - 1], Source::Joint("lfingers".into()), "{}", found.describe());
    let got = clip.features(Quirks::Corrected);
    let worst = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "features differ by up to {worst}\n{}", found.describe());
}

#[test]
fn a_prop_before_the_character_leaves_its_map_features_and_round_trip_as_they_were() {
    // A hierarchy of its own before the character's, as a capture with a tracked prop holds it:
    // the prop is joint 0, so nothing may take joint 0 for the character's root.
    let test = "automap::a_prop_before_the_character_leaves_its_map_features_and_round_trip_as_they_were";
    let Some(path) = shared::shared_file(test, "data/bandai-namco-2/dataset-2_walk-turn-left_feminine_003.bvh") else {
        return;
    };
    let original = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
    let want = original.features(Quirks::Corrected);
    let all = [Channel::PositionX, Channel::PositionY, Channel::PositionZ];
    let channels = [all.as_slice(), &[Channel::RotationZ, Channel::RotationX, Channel::RotationY]].concat();
    let prop =
        Joint { name: "Sword".into(), parent: None, offset: Vec3::ZERO, channels, end_site: Some(Vec3::Y * 80.0) };
    let moving = |f: usize| (Vec3::new(f as f32, 100.0, 20.0), Quat::from_rotation_z(0.02 * f as f32));
    let mut rebuilt = Rebuild { motion: bvh::read(&path).unwrap() }.insert(0, prop, moving, &[]);
    // The character placed by its root alone, as a rig whose hips have no position channels: the
    // hips' translation goes to `joint_Root` above them, which never turns in these captures.
    let m = &mut rebuilt.motion;
    let (root, hips, n) = (m.skeleton.find("joint_Root").unwrap(), m.skeleton.find("Hips").unwrap(), m.skeleton.len());
    assert!(m.rotations.iter().skip(root).step_by(n).all(|r| r.abs_diff_eq(Quat::IDENTITY, 1e-6)));
    for f in 0..m.frames() {
        m.translations[f * n + root] = m.translations[f * n + hips];
        m.translations[f * n + hips] = Vec3::ZERO;
    }
    m.skeleton.joints[hips].offset = Vec3::ZERO;
    m.skeleton.joints[hips].channels.retain(|c| c.is_rotation());
    let written = rebuilt.write(&scratch("prop"), "prop");
    let clip = Clip::load(&written, &SkeletonChoice::Auto, 60.0).unwrap();
    assert_eq!(clip.source.skeleton.joints[0].name, "Sword");
    assert_eq!(clip.binding.map.name, original.binding.map.name);
    let got = clip.features(Quirks::Corrected);
    let worst = got.data.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "the features move by up to {worst} with a prop beside the character");
    let error = round_trip_of(&clip);
    assert!(error < 0.05, "round trip {error} cm");
    // Written back onto its own file as a changed copy of it, the prop goes on moving.
    let target = Target::following(&clip.source, &clip.binding, 60.0);
    let back = clip::to_motion(&got.data, got.frame_time, got.placement, &target).unwrap();
    let input = manifold_motion::resample::resample(&clip.source, 60.0);
    let worst = (0..got.frames())
        .map(|f| {
            let (a, b) = (input.pose(f), back.pose(f));
            (a.positions[0] - b.positions[0]).length() + a.rotations[0].angle_between(b.rotations[0])
        })
        .fold(0.0f32, f32::max);
    let moved = (input.pose(got.frames() - 1).positions[0] - input.pose(0).positions[0]).length();
    assert!(moved > 50.0, "the prop moves {moved}");
    assert!(worst < 1e-3, "the prop comes back up to {worst} (units and radians) off its own motion");
}

/// Every limb's bones in `motion` 10 % shorter (the arms) or longer (the legs), position channels
/// and all: another body on the same rig.
fn other_proportions(motion: &mut Motion) {
    let n = motion.skeleton.len();
    for (j, joint) in motion.skeleton.joints.iter_mut().enumerate() {
        let name = joint.name.to_lowercase();
        let k = if ["arm", "hand", "elbow"].iter().any(|w| name.contains(w)) {
            0.9
        } else if ["leg", "foot", "toe", "knee", "shin", "thigh"].iter().any(|w| name.contains(w)) {
            1.1
        } else {
            continue;
        };
        joint.offset *= k;
        for t in motion.translations.iter_mut().skip(j).step_by(n) {
            *t *= k;
        }
    }
}

/// The rig of `motion` under an exporter's character prefix, so that it is another rig by name.
fn prefixed(motion: &mut Motion) {
    for joint in &mut motion.skeleton.joints {
        joint.name = format!("Character1_{}", joint.name);
    }
}

/// `motion` on a rig whose arms hang `deg` lower at rest (an A-pose for a T-pose), each arm's
/// bones below the shoulder turned so, with the motion the same in the world. Per joint, the turn
/// from its world rotation to the new rig's (`R⁻¹` in the arms, none elsewhere).
fn arms_lowered(motion: &mut Motion, binding: &Binding, deg: f32) -> Vec<Quat> {
    let n = motion.skeleton.len();
    let mut after = vec![Quat::IDENTITY; n];
    let down = binding.map.up.to_y_up().inverse() * -Vec3::Y;
    let rest = motion.skeleton.rest_positions();
    for (arm, fore) in [(joint::LEFT_ARM, joint::LEFT_FORE_ARM), (joint::RIGHT_ARM, joint::RIGHT_FORE_ARM)] {
        let (Some(a), Some(b)) = (binding.indices[arm], binding.indices[fore]) else { continue };
        let along = (rest[b] - rest[a]).normalize();
        let r = Quat::from_axis_angle(along.cross(down).normalize(), deg.to_radians());
        let arm: Vec<usize> = (0..n).filter(|&k| k == a || motion.skeleton.is_below(k, a)).collect();
        for k in arm {
            let joint = &mut motion.skeleton.joints[k];
            joint.end_site = joint.end_site.map(|e| r * e);
            if k != a {
                joint.offset = r * joint.offset;
            }
            for f in 0..motion.frames() {
                let i = f * n + k;
                if k == a {
                    motion.rotations[i] = (motion.rotations[i] * r.inverse()).normalize();
                } else {
                    motion.translations[i] = r * motion.translations[i];
                    motion.rotations[i] = (r * motion.rotations[i] * r.inverse()).normalize();
                }
            }
            after[k] = r.inverse();
        }
    }
    after
}

/// A measurement, not a check (run it with `--ignored`): clips put back onto their own rigs from
/// the first frame, as `retarget --onto FILE` and `synth --onto` put results back, and onto the
/// next file's rig with other limb lengths (from its first frame, and from the input's frames as
/// `Target::onto` does), and each mapped joint's rotation compared with the capture's, the mean
/// angle between the two over the frames, by group of joints: the README's figures for "The way
/// back".
#[test]
#[ignore]
fn measure_rotations_put_back_from_the_first_frame() {
    let test = "automap::measure_rotations_put_back_from_the_first_frame";
    // Onto its own rig; onto the next file's; that under other names (another rig, of the same
    // rest); and that with its arms 60° lower at rest too.
    #[derive(Clone, Copy, PartialEq)]
    enum Onto {
        Own,
        Next,
        Renamed,
        ArmsDown,
    }
    let sets = [
        ("cmu-daz", "data/cmu-daz", 1, Onto::Own),
        ("cmu-daz, each onto the next file", "data/cmu-daz", 1, Onto::Next),
        ("cmu-daz, each onto the next file under other names", "data/cmu-daz", 1, Onto::Renamed),
        (
            "cmu-daz, each onto the next file under other names, its arms 60° lower at rest",
            "data/cmu-daz",
            1,
            Onto::ArmsDown,
        ),
        ("Bandai-Namco, every 40th", "data/bandai-namco-2", 40, Onto::Own),
        ("Bandai-Namco, every 40th, each onto the next file", "data/bandai-namco-2", 40, Onto::Next),
        (
            "Bandai-Namco, every 40th, each onto the next file under other names",
            "data/bandai-namco-2",
            40,
            Onto::Renamed,
        ),
        ("Xia", "data/cmu-xia-sample", 1, Onto::Own),
        ("Xia, each onto the other under other names", "data/cmu-xia-sample", 1, Onto::Renamed),
        (
            "Xia, each onto the other under other names, its arms 60° lower at rest",
            "data/cmu-xia-sample",
            1,
            Onto::ArmsDown,
        ),
    ];
    let groups: [(&str, &[usize]); 9] = [
        ("head", &[joint::NECK + 1]),
        ("toes", &[joint::LEFT_TOE, joint::RIGHT_TOE]),
        ("upper arms", &[joint::LEFT_ARM, joint::RIGHT_ARM]),
        ("forearms", &[joint::LEFT_FORE_ARM, joint::RIGHT_FORE_ARM]),
        ("hands", &[joint::LEFT_HAND, joint::RIGHT_HAND]),
        ("thighs", &[joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG]),
        ("shins", &[joint::LEFT_LEG, joint::RIGHT_LEG]),
        ("feet", &[joint::LEFT_FOOT, joint::RIGHT_FOOT]),
        ("spine and neck", &[joint::SPINE, joint::SPINE + 1, joint::NECK]),
    ];
    for (name, relative, every, onto_next) in sets {
        let mut how_onto = Vec::new();
        let Some(dir) = shared::shared_dir(test, relative) else { return };
        let files = shared::bvh_files(&dir);
        let files: Vec<PathBuf> = files.into_iter().step_by(every).collect();
        // Per way back, per group and for every mapped joint: the sum of per-joint means, and how
        // many. From the target's first frame as IK leaves them, and with the open turns carried
        // from the capture; onto another file of the rig, also from the input's frames.
        let ways = ["as IK leaves them", "the open turns carried", "Target::onto"];
        let mut sums = vec![vec![(0.0f64, 0usize); groups.len() + 1]; ways.len()];
        let mut measured = 0;
        for (k, path) in files.iter().enumerate() {
            let clip = Clip::load(path, &SkeletonChoice::Auto, 60.0).unwrap_or_else(|e| panic!("{e}"));
            let input = manifold_motion::resample::resample(&clip.source, 60.0);
            let f = clip.features(Quirks::Corrected);
            // Onto its own rig, or onto the next file's (one rig) with its limbs' bones made 10 %
            // shorter or longer, as another performer's or character's file of the rig.
            let mut onto = match onto_next {
                Onto::Own => clip.clone(),
                _ => {
                    let mut other = bvh::read(&files[(k + 1) % files.len()]).unwrap();
                    other_proportions(&mut other);
                    Clip::from_motion(path, other, &SkeletonChoice::Auto, 60.0).unwrap()
                }
            };
            let names = |m: &Motion| m.skeleton.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
            if names(&onto.source) != names(&clip.source) {
                continue; // cmu-daz's two ASF clips, on another rig
            }
            // Per joint, from the capture's world rotation to the truth on the rig it goes onto.
            let mut truth = vec![Quat::IDENTITY; clip.source.skeleton.len()];
            if matches!(onto_next, Onto::Renamed | Onto::ArmsDown) {
                let mut other = onto.source.clone();
                if onto_next == Onto::ArmsDown {
                    truth = arms_lowered(&mut other, &onto.binding, 60.0);
                }
                prefixed(&mut other);
                onto = Clip::from_motion(path, other, &SkeletonChoice::Auto, 60.0).unwrap();
            }
            measured += 1;
            let back = |target: &Target| clip::to_motion(&f.data, f.frame_time, f.placement, target).unwrap();
            let held = back(&Target::of(&onto.source, &onto.binding));
            let mut carried = held.clone();
            clip::carry_open_turns(&mut carried, &onto.binding, &input, &clip.binding);
            let mut results = vec![held, carried];
            if onto_next != Onto::Own {
                // As `retarget` does, which carries nothing onto a result that follows the input.
                let (target, how) = Target::onto(&onto.source, &onto.binding, &clip.source, &clip.binding, 60.0);
                how_onto.push(how);
                results.push(back(&target));
            }
            let frames = f.frames().min(input.frames());
            for (back, sums) in results.iter().zip(&mut sums) {
                let off = |j: usize| {
                    let sum: f64 = (0..frames)
                        .map(|k| {
                            f64::from((input.pose(k).rotations[j] * truth[j]).angle_between(back.pose(k).rotations[j]))
                        })
                        .sum();
                    (sum / frames as f64).to_degrees()
                };
                for (c, index) in clip.binding.indices.iter().enumerate().skip(1) {
                    let Some(j) = *index else { continue };
                    let group = groups.iter().position(|(_, joints)| joints.contains(&c));
                    for g in group.into_iter().chain([groups.len()]) {
                        sums[g].0 += off(j);
                        sums[g].1 += 1;
                    }
                }
            }
        }
        let mean = |(sum, n): (f64, usize)| sum / n.max(1) as f64;
        if !how_onto.is_empty() {
            let count = |o: clip::Onto| how_onto.iter().filter(|&&h| h == o).count();
            eprintln!(
                "{name}: Target::onto from the rests {}, the own rig {}, the first frame {}",
                count(clip::Onto::Rests),
                count(clip::Onto::OwnRig),
                count(clip::Onto::FirstFrame)
            );
        }
        for (how, sums) in ways.into_iter().zip(&sums).filter(|(_, sums)| sums[groups.len()].1 > 0) {
            let mut line = format!("{name} ({} clips), {how}:", measured);
            for (g, (label, _)) in groups.iter().enumerate() {
                line += &format!(" {label} {:.1}°,", mean(sums[g]));
            }
            eprintln!("{line} every mapped joint {:.1}°", mean(sums[groups.len()]));
        }
    }
}
