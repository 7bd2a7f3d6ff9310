//! Joint maps: which joint of a source skeleton plays each canonical joint, the built-in maps,
//! and how a file's map is chosen.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{Quat, Vec3};
use serde::Deserialize;

use super::binding::Binding;
use super::derived_how;
use crate::automap;
use crate::canonical::{JOINTS, NAMES, joint};
use crate::error::{Error, Result};
use crate::skeleton::Motion;

/// Where a canonical joint comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A joint of the source skeleton, by name.
    Joint(String),
    /// Derived from the joints around it: the hand-index joints of skeletons without fingers
    /// extended from the hand along forearm→hand by the canonical bone length; the neck of a rig whose
    /// head sits on the chest, on the line between the two at the canonical skeleton's ratio; the
    /// head of a rig that ends at the neck, along chest→neck by the canonical bone; the head and the
    /// neck of a rig whose spine ends at the chest, on along the spine and turning with the chest
    /// (`Binding::set_a_bare_head_on_the_chest`); the toe of a foot
    /// that ends the leg, the canonical foot turned to face where the hips face, and placed in the
    /// foot's frame so that it turns with the foot where the foot joint rotates.
    Extend,
    /// The End Site of a joint of the source skeleton, by name (the toes of rigs without toe joints).
    EndSite(String),
}

/// The axis a file's skeleton stands along, taken to +Y on the way in and back on the way out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Up {
    #[default]
    PosY,
    NegY,
    PosZ,
    NegZ,
    PosX,
    NegX,
}

impl Up {
    pub const ALL: [Up; 6] = [Up::PosY, Up::NegY, Up::PosZ, Up::NegZ, Up::PosX, Up::NegX];

    pub fn name(self) -> &'static str {
        match self {
            Up::PosY => "+y",
            Up::NegY => "-y",
            Up::PosZ => "+z",
            Up::NegZ => "-z",
            Up::PosX => "+x",
            Up::NegX => "-x",
        }
    }

    /// `y`, `+y`, `-z`, … (case ignored).
    pub fn parse(text: &str) -> Option<Up> {
        let t = text.trim().to_ascii_lowercase();
        let t = if t.len() == 1 { format!("+{t}") } else { t };
        Up::ALL.into_iter().find(|u| u.name() == t)
    }

    pub fn axis(self) -> Vec3 {
        match self {
            Up::PosY => Vec3::Y,
            Up::NegY => Vec3::NEG_Y,
            Up::PosZ => Vec3::Z,
            Up::NegZ => Vec3::NEG_Z,
            Up::PosX => Vec3::X,
            Up::NegX => Vec3::NEG_X,
        }
    }

    /// The axis nearest a direction.
    pub fn nearest(v: Vec3) -> Up {
        Up::ALL.into_iter().max_by(|a, b| a.axis().dot(v).total_cmp(&b.axis().dot(v))).unwrap_or_default()
    }

    /// The rotation that takes this axis to +Y: a quarter turn about X for ±Z (so +Z up, −Y forward
    /// becomes Y up, Z forward), about Z for ±X, a half turn about X for −Y.
    pub fn to_y_up(self) -> Quat {
        use std::f32::consts::{FRAC_PI_2, PI};
        match self {
            Up::PosY => Quat::IDENTITY,
            Up::NegY => Quat::from_rotation_x(PI),
            Up::PosZ => Quat::from_rotation_x(-FRAC_PI_2),
            Up::NegZ => Quat::from_rotation_x(FRAC_PI_2),
            Up::PosX => Quat::from_rotation_z(FRAC_PI_2),
            Up::NegX => Quat::from_rotation_z(-FRAC_PI_2),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    pub name: String,
    /// Centimetres per source length unit, for reporting errors in cm.
    pub unit_cm: f64,
    /// One entry per canonical joint after the reference joint (`NAMES[1..]`).
    pub sources: Vec<Source>,
    /// The source's up axis.
    pub up: Up,
}

/// Canonical joints a map may leave out; they are derived by [`Source::Extend`].
pub const DERIVABLE: [usize; 6] =
    [joint::LEFT_TOE, joint::RIGHT_TOE, joint::NECK, joint::NECK + 1, joint::LEFT_HAND_INDEX, joint::RIGHT_HAND_INDEX];

impl JointMap {
    /// The CMU 31-joint naming (Hips, LHipJoint, LeftUpLeg, …, RThumb): the canonical names are CMU's.
    pub fn cmu() -> JointMap {
        JointMap {
            name: "cmu".into(),
            unit_cm: 5.644,
            sources: NAMES[1..].iter().map(|n| Source::Joint(n.to_string())).collect(),
            up: Up::PosY,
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
        JointMap { name: "bandai".into(), unit_cm: 1.0, sources, up: Up::PosY }
    }

    pub fn builtin() -> [JointMap; 2] {
        [JointMap::cmu(), JointMap::bandai()]
    }

    /// Whether both toes are joints of the source (neither derived nor an End Site).
    pub fn toes_are_joints(&self) -> bool {
        [joint::LEFT_TOE, joint::RIGHT_TOE].iter().all(|&j| matches!(self.sources.get(j - 1), Some(Source::Joint(_))))
    }

    /// Whether the map a dataset records by `name` ([`crate::dataset::FileEntry::joint_map`]) put
    /// both toes on joints: a built-in map's name, or the synthetic set's (`canonical`). A user's map
    /// or an automatic one (`auto`) may not have; a user's map named like a built-in one is taken
    /// for it.
    pub fn named_with_toe_joints(name: &str) -> bool {
        name == crate::dataset::SYNTHETIC_MAP
            || JointMap::builtin().iter().any(|m| m.name == name && m.toes_are_joints())
    }

    /// A user map:
    ///
    /// ```toml
    /// name = "my-rig"      # optional, defaults to the file name
    /// unit_cm = 1.0        # centimetres per length unit of the BVH files
    /// up = "+y"            # optional: the axis the skeleton stands along (+y, +z, …)
    /// [joints]             # canonical name = source joint name
    /// Hips = "pelvis"
    /// LeftUpLeg = "thigh_l"
    /// # … every canonical joint; LeftHandIndex1, RightHandIndex1, Neck1, Head and the toes may be
    /// # left out (derived)
    /// [end_sites]          # optional: canonical joints played by a joint's End Site
    /// LeftToeBase = "foot_l"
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
            up: Option<String>,
            joints: BTreeMap<String, String>,
            #[serde(default)]
            end_sites: BTreeMap<String, String>,
        }
        let file: File = toml::from_str(text).map_err(|e| fail(e.to_string()))?;
        if !(file.unit_cm.is_finite() && file.unit_cm > 0.0) {
            return Err(fail(format!("unit_cm = {} must be a positive number of centimetres", file.unit_cm)));
        }
        let up = match &file.up {
            None => Up::PosY,
            Some(text) => Up::parse(text)
                .ok_or_else(|| fail(format!("up = {text:?} is not an axis; write one of +y, -y, +z, -z, +x, -x")))?,
        };
        for table in [&file.joints, &file.end_sites] {
            if let Some(unknown) = table.keys().find(|k| !NAMES[1..].contains(&k.as_str())) {
                return Err(fail(format!("`{unknown}` is not a canonical joint; they are: {}", NAMES[1..].join(", "))));
            }
        }
        if let Some(both) = file.end_sites.keys().find(|k| file.joints.contains_key(*k)) {
            return Err(fail(format!("`{both}` is in both [joints] and [end_sites]; keep one")));
        }
        let mut missing = Vec::new();
        let mut sources = Vec::with_capacity(JOINTS - 1);
        for (j, name) in NAMES.iter().enumerate().skip(1) {
            match (file.joints.get(*name), file.end_sites.get(*name)) {
                (Some(source), _) => sources.push(Source::Joint(source.clone())),
                (None, Some(owner)) => sources.push(Source::EndSite(owner.clone())),
                (None, None) if DERIVABLE.contains(&j) => sources.push(Source::Extend),
                (None, None) => missing.push(*name),
            }
        }
        if !missing.is_empty() {
            return Err(fail(format!("[joints] leaves required canonical joints unmapped: {}", missing.join(", "))));
        }
        let default_name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Ok(JointMap { name: file.name.unwrap_or(default_name), unit_cm: file.unit_cm, sources, up })
    }

    /// The map as TOML, the format [`JointMap::from_toml`] reads.
    pub fn to_toml(&self) -> String {
        let mut out = format!(
            "name = {}\nunit_cm = {}\nup = {:?}\n\n[joints]\n",
            toml_string(&self.name),
            self.unit_cm,
            self.up.name()
        );
        let mut end_sites = String::new();
        for (j, (name, source)) in NAMES[1..].iter().zip(&self.sources).enumerate() {
            match source {
                Source::Joint(s) => out.push_str(&format!("{name} = {}\n", toml_string(s))),
                Source::Extend => out.push_str(&format!("# {name}: derived ({})\n", derived_how(j + 1))),
                Source::EndSite(s) => end_sites.push_str(&format!("{name} = {}\n", toml_string(s))),
            }
        }
        if !end_sites.is_empty() {
            out.push_str(&format!("\n[end_sites]\n{end_sites}"));
        }
        out
    }
}

/// The built-in map that fits `motion`'s rig, if any: one whose joint names the skeleton has, and
/// whose unit its legs measure in.
///
/// Names alone are not enough: orangeduck's Geno rig has every one of CMU's names, `Neck1` and
/// `LeftHandIndex1` among them, in centimetres with four spine joints, and read as CMU it was in
/// units 5.6 times too large, its chest the second spine joint, far below the arms. (The unit comes
/// from the bones, whatever the first frame's pose; the up axis, which comes from that pose, is left
/// to the map, so a CMU clip that starts lying down still reads as CMU.)
pub fn detect(motion: &Motion) -> Option<JointMap> {
    let named = JointMap::builtin().into_iter().find(|map| {
        map.sources.iter().all(|s| match s {
            Source::Joint(name) | Source::EndSite(name) => motion.skeleton.find(name).is_some(),
            Source::Extend => true,
        })
    })?;
    match automap::find(motion) {
        Ok(found) if found.map.unit_cm != named.unit_cm => None,
        _ => Some(named),
    }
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

    /// The binding of `motion`'s skeleton: a given map's, a built-in map that fits it ([`detect`]),
    /// or one found from the rig itself ([`automap::find`]), which the binding carries in `found`.
    pub fn bind(&self, motion: &Motion, path: &Path) -> Result<Binding> {
        match self {
            SkeletonChoice::Map(map) => map.bind_motion(motion, path),
            SkeletonChoice::Auto => match detect(motion) {
                Some(map) => map.bind_motion(motion, path),
                None => match automap::find(motion) {
                    Ok(found) => {
                        let mut binding = found.map.bind_motion(motion, path)?;
                        binding.found = Some(Box::new(found));
                        Ok(binding)
                    }
                    Err(unmapped) => Err(Error::Unmapped {
                        path: path.into(),
                        problem: unmapped.problem.clone(),
                        unmapped: Box::new(unmapped),
                    }),
                },
            },
        }
    }
}

/// A TOML basic string of `text`: quotes, backslashes and control characters escaped, so that a joint
/// name from a file stays one value.
pub(crate) fn toml_string(text: &str) -> String {
    let mut out = String::from("\"");
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
