//! Joint maps and retargeting onto the canonical skeleton.
//!
//! A [`JointMap`] names, for each canonical joint, the source joint that plays it. Retargeting runs
//! forward kinematics on the source, keeps the mapped joints in canonical order, derives the ones the
//! source lacks, and scales everything so that the source's leg length (thigh plus shin) equals the
//! canonical one. That makes cm, inch and metre files alike.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde::Deserialize;

use crate::canonical::{self, JOINTS, NAMES, joint};
use crate::error::{Error, Result};
use crate::skeleton::{Motion, Skeleton};

/// Where a canonical joint comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A joint of the source skeleton, by name.
    Joint(String),
    /// Extended from the parent along the grandparent→parent direction by the canonical bone length
    /// (the hand-index joints of skeletons without fingers: forearm→hand, extended).
    Extend,
}

#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    pub name: String,
    /// Centimetres per source length unit, for reporting errors in cm.
    pub unit_cm: f64,
    /// One entry per canonical joint after the reference joint (`NAMES[1..]`).
    pub sources: Vec<Source>,
}

/// Canonical joints a map may leave out; they are derived by [`Source::Extend`].
pub const DERIVABLE: [usize; 2] = [joint::LEFT_HAND_INDEX, joint::RIGHT_HAND_INDEX];

impl JointMap {
    /// The CMU 31-joint naming (Hips, LHipJoint, LeftUpLeg, …, RThumb): the canonical names are CMU's.
    pub fn cmu() -> JointMap {
        JointMap {
            name: "cmu".into(),
            unit_cm: 5.644,
            sources: NAMES[1..].iter().map(|n| Source::Joint(n.to_string())).collect(),
        }
    }

    /// The Bandai-Namco Research Motiondataset 22-joint naming (joint_Root, Hips, Spine, Chest, …,
    /// Toes_R). It has no finger joints, so the hand-index joints are derived.
    pub fn bandai() -> JointMap {
        let names = [
            "Hips",
            "UpperLeg_L",
            "LowerLeg_L",
            "Foot_L",
            "Toes_L",
            "UpperLeg_R",
            "LowerLeg_R",
            "Foot_R",
            "Toes_R",
            "Spine",
            "Chest",
            "Neck",
            "Head",
            "UpperArm_L",
            "LowerArm_L",
            "Hand_L",
            "",
            "UpperArm_R",
            "LowerArm_R",
            "Hand_R",
            "",
        ];
        let sources =
            names.iter().map(|n| if n.is_empty() { Source::Extend } else { Source::Joint(n.to_string()) }).collect();
        JointMap { name: "bandai".into(), unit_cm: 1.0, sources }
    }

    pub fn builtin() -> [JointMap; 2] {
        [JointMap::cmu(), JointMap::bandai()]
    }

    /// A user map:
    ///
    /// ```toml
    /// name = "my-rig"      # optional, defaults to the file name
    /// unit_cm = 1.0        # centimetres per length unit of the BVH files
    /// [joints]             # canonical name = source joint name
    /// Hips = "pelvis"
    /// LeftUpLeg = "thigh_l"
    /// # … every canonical joint; LeftHandIndex1 and RightHandIndex1 may be left out and are then derived
    /// ```
    pub fn from_toml(path: &Path) -> Result<JointMap> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.into(), source })?;
        JointMap::parse_toml(&text, path)
    }

    /// A joint map from the text of a TOML file; `path` names it in errors (and its stem is the
    /// map's default name).
    pub fn parse_toml(text: &str, path: &Path) -> Result<JointMap> {
        let fail = |problem: String| Error::JointMap { path: path.to_path_buf(), problem };
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            name: Option<String>,
            unit_cm: f64,
            joints: BTreeMap<String, String>,
        }
        let file: File = toml::from_str(text).map_err(|e| fail(e.to_string()))?;
        if !(file.unit_cm.is_finite() && file.unit_cm > 0.0) {
            return Err(fail(format!("unit_cm = {} must be a positive number of centimetres", file.unit_cm)));
        }
        if let Some(unknown) = file.joints.keys().find(|k| !NAMES[1..].contains(&k.as_str())) {
            return Err(fail(format!("`{unknown}` is not a canonical joint; they are: {}", NAMES[1..].join(", "))));
        }
        let mut missing = Vec::new();
        let mut sources = Vec::with_capacity(JOINTS - 1);
        for (j, name) in NAMES.iter().enumerate().skip(1) {
            match file.joints.get(*name) {
                Some(source) => sources.push(Source::Joint(source.clone())),
                None if DERIVABLE.contains(&j) => sources.push(Source::Extend),
                None => missing.push(*name),
            }
        }
        if !missing.is_empty() {
            return Err(fail(format!("[joints] leaves required canonical joints unmapped: {}", missing.join(", "))));
        }
        let default_name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Ok(JointMap { name: file.name.unwrap_or(default_name), unit_cm: file.unit_cm, sources })
    }

    /// The map as TOML, the format [`JointMap::from_toml`] reads.
    pub fn to_toml(&self) -> String {
        let mut out = format!("name = {:?}\nunit_cm = {}\n\n[joints]\n", self.name, self.unit_cm);
        for (name, source) in NAMES[1..].iter().zip(&self.sources) {
            match source {
                Source::Joint(s) => out.push_str(&format!("{name} = {s:?}\n")),
                Source::Extend => out.push_str(&format!("# {name}: derived (hand extended by the canonical bone)\n")),
            }
        }
        out
    }

    /// Resolves the map's names on `skeleton`; an error lists every source joint it lacks.
    pub fn bind(&self, skeleton: &Skeleton, path: &Path) -> Result<Binding> {
        let mut indices = [None; JOINTS];
        let mut missing = Vec::new();
        for (j, source) in self.sources.iter().enumerate() {
            if let Source::Joint(name) = source {
                match skeleton.find(name) {
                    Some(i) => indices[j + 1] = Some(i),
                    None => missing.push(format!("{} (as {name})", NAMES[j + 1])),
                }
            }
        }
        if !missing.is_empty() {
            return Err(Error::UnmappedJoints { path: path.into(), missing: missing.join(", ") });
        }
        let rest = skeleton.rest_positions();
        let at = |j: usize| indices[j].map(|i| rest[i]);
        let leg = |a, b, c| Some((at(b)? - at(a)?).length() + (at(c)? - at(b)?).length());
        let left = leg(joint::LEFT_UP_LEG, joint::LEFT_LEG, joint::LEFT_FOOT);
        let right = leg(joint::RIGHT_UP_LEG, joint::RIGHT_LEG, joint::RIGHT_FOOT);
        let source_leg = 0.5 * (left.unwrap_or(0.0) + right.unwrap_or(0.0));
        if !(source_leg.is_finite() && source_leg > 1e-6) {
            return Err(Error::Unusable {
                path: path.into(),
                problem: "the rest pose has zero-length legs, so the skeleton cannot be scaled".into(),
            });
        }
        Ok(Binding { map: self.clone(), indices, scale: canonical::leg_length() / source_leg })
    }
}

/// The built-in map whose names the skeleton has, if any.
pub fn detect(skeleton: &Skeleton) -> Option<JointMap> {
    JointMap::builtin().into_iter().find(|map| {
        map.sources.iter().all(|s| match s {
            Source::Joint(name) => skeleton.find(name).is_some(),
            Source::Extend => true,
        })
    })
}

/// How to choose the joint map of a file.
#[derive(Clone, Debug)]
pub enum SkeletonChoice {
    Auto,
    Map(JointMap),
}

impl SkeletonChoice {
    /// `auto`, `cmu`, `bandai`, or the path of a TOML map.
    pub fn parse(text: &str) -> Result<SkeletonChoice> {
        Ok(match text {
            "auto" => SkeletonChoice::Auto,
            "cmu" => SkeletonChoice::Map(JointMap::cmu()),
            "bandai" => SkeletonChoice::Map(JointMap::bandai()),
            path => SkeletonChoice::Map(JointMap::from_toml(Path::new(path))?),
        })
    }

    pub fn bind(&self, skeleton: &Skeleton, path: &Path) -> Result<Binding> {
        match self {
            SkeletonChoice::Map(map) => map.bind(skeleton, path),
            SkeletonChoice::Auto => match detect(skeleton) {
                Some(map) => map.bind(skeleton, path),
                None => {
                    let mut joints: Vec<&str> = skeleton.joints.iter().map(|j| j.name.as_str()).take(8).collect();
                    if skeleton.len() > 8 {
                        joints.push("…");
                    }
                    Err(Error::UnknownSkeleton { path: path.into(), joints: joints.join(", ") })
                }
            },
        }
    }
}

/// A joint map resolved on one skeleton.
#[derive(Clone, Debug)]
pub struct Binding {
    pub map: JointMap,
    /// Source joint index per canonical joint (`None` for the reference and derived joints).
    pub indices: [Option<usize>; JOINTS],
    /// Canonical units per source unit.
    pub scale: f32,
}

impl Binding {
    /// Centimetres per canonical unit for motion from this source.
    pub fn cm_per_unit(&self) -> f64 {
        self.map.unit_cm / f64::from(self.scale)
    }
}

/// Motion on the canonical joints: global positions in canonical units, Y up.
#[derive(Clone, Debug, PartialEq)]
pub struct CanonicalMotion {
    /// (frames, JOINTS); joint 0, the reference joint, is filled in by the features.
    pub positions: Vec<Vec3>,
    pub frame_time: f64,
}

impl CanonicalMotion {
    pub fn frames(&self) -> usize {
        self.positions.len() / JOINTS
    }

    pub fn frame(&self, f: usize) -> &[Vec3] {
        &self.positions[f * JOINTS..(f + 1) * JOINTS]
    }

    /// Left and right swapped and X negated: the motion seen in a mirror.
    pub fn mirrored(&self) -> CanonicalMotion {
        let mut positions = Vec::with_capacity(self.positions.len());
        for f in 0..self.frames() {
            let frame = self.frame(f);
            positions.extend(canonical::MIRROR.iter().map(|&m| frame[m] * Vec3::new(-1.0, 1.0, 1.0)));
        }
        CanonicalMotion { positions, frame_time: self.frame_time }
    }
}

/// The source motion's canonical joint positions.
pub fn to_canonical(motion: &Motion, binding: &Binding) -> CanonicalMotion {
    let global = motion.global_positions();
    let joints = motion.skeleton.len();
    let mut positions = Vec::with_capacity(motion.frames() * JOINTS);
    for f in 0..motion.frames() {
        let frame = &global[f * joints..(f + 1) * joints];
        let start = positions.len();
        for j in 0..JOINTS {
            let p = binding.indices[j].map_or(Vec3::ZERO, |i| frame[i] * binding.scale);
            positions.push(p);
        }
        derive_missing(&mut positions[start..], binding);
    }
    CanonicalMotion { positions, frame_time: motion.frame_time }
}

fn derive_missing(frame: &mut [Vec3], binding: &Binding) {
    for (j, source) in binding.map.sources.iter().enumerate() {
        let j = j + 1;
        if *source == Source::Extend {
            let parent = canonical::PARENTS[j].unwrap_or(0);
            let grand = canonical::PARENTS[parent].unwrap_or(0);
            let direction = (frame[parent] - frame[grand]).normalize_or(Vec3::X);
            frame[j] = frame[parent] + direction * canonical::bone_length(j);
        }
    }
}
