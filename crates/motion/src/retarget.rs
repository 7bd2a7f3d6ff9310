//! Joint maps and retargeting onto the canonical skeleton.
//!
//! A [`JointMap`] names, for each canonical joint, the source joint that plays it. Retargeting runs
//! forward kinematics on the source, keeps the mapped joints in canonical order, derives the ones the
//! source lacks, and scales everything so that the source's leg length (thigh plus shin) equals the
//! canonical one. That makes cm, inch and metre files alike.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{Mat3, Quat, Vec3};
use serde::Deserialize;

use crate::automap::{self, Found};
use crate::canonical::{self, JOINTS, NAMES, joint};
use crate::error::{Error, Result};
use crate::features::Quirks;
use crate::layout;
use crate::skeleton::{Motion, Pose, Skeleton, forward_kinematics};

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

/// Whose body the features are in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Proportions {
    /// Every bone at the canonical skeleton's length, along the capture's own direction: every clip
    /// in one body, whoever performed it.
    #[default]
    Canonical,
    /// The source's own bone lengths, scaled by its legs (before proportions were recorded).
    Source,
    /// As [`Proportions::Canonical`], and the pelvis in the canonical skeleton's shape too: the hips
    /// and spine joints put where the canonical skeleton has them relative to the two hip joints,
    /// which a rig's maker places by convention (Bandai-Namco's hips joint 4 cm above the hip
    /// joints, CMU's 12), and the legs moved apart or together to the canonical pelvis width. See
    /// [`CanonicalMotion::with_canonical_pelvis`].
    CanonicalPelvis,
    /// As [`Proportions::CanonicalPelvis`], and the feet in the canonical shape too: each clip's toes
    /// turned about the ankles so that a flat foot is pitched as the canonical skeleton's is. Where
    /// a rig puts its ankle and toe joints is its maker's choice, and each capture's solve onto it:
    /// with the foot flat on the floor it falls from the ankle to the toe by 39° on Bandai-Namco's
    /// rig, 14° on CMU's, and 14–38° over the CMU subjects of cmu-daz on its one DAZ skeleton. See
    /// [`CanonicalMotion::with_canonical_feet`].
    CanonicalPelvisFeet,
    /// As [`Proportions::CanonicalPelvisFeet`], and the shoulders in the canonical shape too: where
    /// the upper arms hang from Neck1 while they hang down, by one turn for the whole clip. Each
    /// rig's maker and each capture's solve put them differently: 20.3° under the line across on
    /// Bandai-Namco's rig (18.3–21.3° by style), 22.2° on cmu-daz's DAZ rig, 10.8° on CMU subject
    /// 16's ASF rig. See [`CanonicalMotion::with_canonical_shoulders`].
    CanonicalPelvisFeetShoulders,
}

impl Proportions {
    pub const ALL: [Proportions; 5] = [
        Proportions::Canonical,
        Proportions::Source,
        Proportions::CanonicalPelvis,
        Proportions::CanonicalPelvisFeet,
        Proportions::CanonicalPelvisFeetShoulders,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Proportions::Canonical => "canonical",
            Proportions::Source => "source",
            Proportions::CanonicalPelvis => "canonical-pelvis",
            Proportions::CanonicalPelvisFeet => "canonical-pelvis-feet",
            Proportions::CanonicalPelvisFeetShoulders => "canonical-pelvis-feet-shoulders",
        }
    }

    pub fn parse(text: &str) -> Option<Proportions> {
        Proportions::ALL.into_iter().find(|p| p.name() == text)
    }

    /// Whether every bone takes the canonical length (all but `source`).
    pub fn is_canonical(self) -> bool {
        self != Proportions::Source
    }

    /// Whether the feet take the canonical shape ([`CanonicalMotion::with_canonical_feet`]).
    pub fn canonical_feet(self) -> bool {
        matches!(self, Proportions::CanonicalPelvisFeet | Proportions::CanonicalPelvisFeetShoulders)
    }
}

/// Motion on the canonical joints: global positions in canonical units, Y up.
#[derive(Clone, Debug, PartialEq)]
pub struct CanonicalMotion {
    /// (frames, JOINTS); joint 0, the reference joint, is filled in by the features.
    pub positions: Vec<Vec3>,
    pub frame_time: f64,
    /// Radians the toes have been turned about the ankles ([`CanonicalMotion::with_canonical_feet`]):
    /// the features record it, and their way back to world space turns the toes back.
    pub toe_turn: f32,
    /// The feet's pitch in the rest pose of the rig the motion was read from, when that pose stands
    /// (radians below the horizontal, ankle to toe): where its maker put the ankle and toe joints.
    pub rest_foot_pitch: Option<f32>,
    /// Whether the toes are points fixed in the feet (End Sites, or derived) rather than joints: a
    /// rig with no toe joint, whose toe is the foot's tip, which goes lower than a toe joint's as
    /// the heel lifts. Where the clip's lowest point lies far under its standing toes, the features'
    /// floor then stands under them rather than at that point ([`crate::features`]).
    pub toe_tips: bool,
    /// The turn given the shoulders in the chest's frame ([`CanonicalMotion::with_canonical_shoulders`]):
    /// the features record it, and their way back to world space turns the shoulders back.
    pub shoulder_turn: Quat,
}

impl CanonicalMotion {
    /// Motion at `positions`, (frames, JOINTS), from no rig: its toes unturned.
    pub fn new(positions: Vec<Vec3>, frame_time: f64) -> CanonicalMotion {
        CanonicalMotion {
            positions,
            frame_time,
            toe_turn: 0.0,
            rest_foot_pitch: None,
            toe_tips: false,
            shoulder_turn: Quat::IDENTITY,
        }
    }

    pub fn frames(&self) -> usize {
        self.positions.len() / JOINTS
    }

    pub fn frame(&self, f: usize) -> &[Vec3] {
        &self.positions[f * JOINTS..(f + 1) * JOINTS]
    }

    /// Motion at this one's rate and with its toes' turn, at `positions`.
    fn with_positions(&self, positions: Vec<Vec3>) -> CanonicalMotion {
        CanonicalMotion { positions, ..*self }
    }

    /// The motion in `proportions`: with [`Proportions::Canonical`], each bone, from the hips out,
    /// keeps its direction and takes the canonical length (a zero-length bone takes the canonical
    /// rest direction); the hips stay where they are.
    pub fn in_proportions(&self, proportions: Proportions) -> CanonicalMotion {
        match proportions {
            Proportions::Source => self.clone(),
            Proportions::Canonical => self.with_bone_lengths(&std::array::from_fn(canonical::bone_length)),
            Proportions::CanonicalPelvis => {
                self.with_bone_lengths(&std::array::from_fn(canonical::bone_length)).with_canonical_pelvis()
            }
            Proportions::CanonicalPelvisFeet => self
                .with_bone_lengths(&std::array::from_fn(canonical::bone_length))
                .with_canonical_pelvis()
                .with_canonical_feet(),
            Proportions::CanonicalPelvisFeetShoulders => self
                .with_bone_lengths(&std::array::from_fn(canonical::bone_length))
                .with_canonical_pelvis()
                .with_canonical_feet()
                .with_canonical_shoulders(),
        }
    }

    /// The pelvis in the canonical skeleton's shape. In each frame the pelvis's frame is taken from
    /// the pose (left along the line between the hip joints, up toward the spine joint square to
    /// it), and in it the hips joint and the spine joint are put where the canonical skeleton has
    /// them relative to the hip joints' midpoint, and the hip joints at the canonical pelvis width
    /// about that midpoint (the canonical left and right made mirror images). The upper body moves
    /// with the spine joint, each leg with its hip joint; nothing turns. So the feet move only
    /// sideways, by half the change of width, and not at all up or down: the floor survives, and a
    /// foot planted while the pelvis faces one way stays planted (it slides only as the pelvis
    /// turns under it, by the width change times the turn).
    pub fn with_canonical_pelvis(&self) -> CanonicalMotion {
        let offset = |j: usize| Vec3::from(canonical::OFFSETS[j]);
        let (l, r) = (offset(joint::LEFT_UP_LEG), offset(joint::RIGHT_UP_LEG));
        // The canonical pelvis in its own frame (x left, y up, z forward), symmetric, about the hip
        // joints' midpoint: the hips joint, the spine joint and the left hip joint.
        let half = Vec3::new((l.x - r.x) * 0.5, (l.y + r.y) * 0.5, (l.z + r.z) * 0.5);
        let mid = Vec3::new(0.0, half.y, half.z);
        let hips_c = -mid;
        let spine_c = offset(joint::SPINE) - mid;
        let width_c = half.x;
        // Which of the three moves each joint takes: the spine's, or a leg's (its hip joint's).
        let groups = [joint::SPINE, joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG];
        let group: [Option<usize>; JOINTS] =
            std::array::from_fn(|j| groups.iter().position(|&g| j == g || ancestors(j).any(|a| a == g)));
        let mut positions = self.positions.clone();
        for frame in positions.chunks_exact_mut(JOINTS) {
            let (left_hip, right_hip) = (frame[joint::LEFT_UP_LEG], frame[joint::RIGHT_UP_LEG]);
            let middle = (left_hip + right_hip) * 0.5;
            let left = (left_hip - right_hip).normalize_or(Vec3::X);
            let rise = frame[joint::SPINE] - middle;
            let up = (rise - left * rise.dot(left)).normalize_or(Vec3::Y);
            let pelvis = Mat3::from_cols(left, up, left.cross(up));
            let hips = middle + pelvis * hips_c;
            let spine = middle + pelvis * spine_c;
            let across = pelvis * Vec3::new(width_c, 0.0, 0.0);
            let moves = [spine - frame[joint::SPINE], middle + across - left_hip, middle - across - right_hip];
            for (at, g) in frame.iter_mut().zip(group) {
                if let Some(g) = g {
                    *at += moves[g];
                }
            }
            frame[joint::HIPS] = hips;
        }
        self.with_positions(positions)
    }

    /// The feet in the canonical skeleton's shape: the toes turned about the ankles, by one angle for
    /// the whole clip, from the pitch of its standing foot to the canonical skeleton's
    /// ([`canonical::foot_pitch`]). The clip's is the median pitch of its flat feet
    /// ([`CanonicalMotion::flat_foot_pitch`]) less [`FLAT_FOOT_LIFT`]: it is the rig's convention and
    /// each capture's solve of it, which vary together (14° to 38° over the CMU subjects of
    /// cmu-daz, on one DAZ skeleton). A clip with too few flat feet, such as a short run, takes the
    /// rig's rest pose when that stands ([`CanonicalMotion::rest_foot_pitch`]); with neither it is
    /// left as it is. The ankles, and so the legs and everything above them, stay where they are;
    /// the features then find the floor under the turned toes. The turn is added to
    /// [`CanonicalMotion::toe_turn`].
    pub fn with_canonical_feet(&self) -> CanonicalMotion {
        let standing = match (self.flat_foot_pitch(), self.rest_foot_pitch) {
            (Some(flat), _) => flat - FLAT_FOOT_LIFT,
            (None, Some(rest)) => rest,
            (None, None) => return self.clone(),
        };
        let turn = standing - canonical::foot_pitch();
        let mut out = self.clone();
        turn_toes(&mut out.positions, turn);
        out.toe_turn += turn;
        out
    }

    /// The shoulders in the canonical skeleton's shape: both upper arms moved about Neck1 by one turn
    /// for the whole clip, in the chest's frame ([`chest`]), from where the clip hangs them
    /// ([`CanonicalMotion::hanging_shoulders`]) to where the canonical skeleton does
    /// ([`canonical_shoulders`]). The turn is the same for both sides, mirrored, so the chest's
    /// frame does not move and [`turn_shoulders`] undoes it exactly. The arms keep their pose and
    /// move with the shoulders (the hands by as much, a few centimetres); nothing below Neck1
    /// moves, so the floor and the contacts survive. A clip whose arms never hang, such as a wave
    /// held up throughout, is left as it is. The turn is put before
    /// [`CanonicalMotion::shoulder_turn`].
    pub fn with_canonical_shoulders(&self) -> CanonicalMotion {
        self.with_canonical_shoulders_by(Hanging::RULE)
    }

    /// [`CanonicalMotion::with_canonical_shoulders`] with the frames where the arms hang found by
    /// `rule` rather than the features' own [`Hanging::RULE`]: to measure what the rule changes.
    pub fn with_canonical_shoulders_by(&self, rule: Hanging) -> CanonicalMotion {
        let Some(hanging) = self.hanging_shoulders_by(rule) else { return self.clone() };
        let turn = Quat::from_rotation_arc(hanging, canonical_shoulders());
        let mut out = self.clone();
        turn_shoulders(&mut out.positions, turn);
        out.shoulder_turn = turn * out.shoulder_turn;
        out
    }

    /// The direction from Neck1 to the shoulders, in the chest's frame ([`chest`]) and the two
    /// sides' mean (the right one mirrored), averaged over the frames where both upper arms hang
    /// by [`Hanging::RULE`]; `None` when too few frames do.
    pub fn hanging_shoulders(&self) -> Option<Vec3> {
        self.hanging_shoulders_by(Hanging::RULE)
    }

    /// [`CanonicalMotion::hanging_shoulders`] with the arms counted as hanging by `rule`.
    pub fn hanging_shoulders_by(&self, rule: Hanging) -> Option<Vec3> {
        let cos = rule.angle.cos();
        let mut sum = Vec3::ZERO;
        let mut frames = 0;
        for f in 0..self.frames() {
            let frame = self.frame(f);
            let chest = chest(frame);
            let down = -chest.y_axis;
            let hangs = |arm: usize| (frame[arm + 1] - frame[arm]).normalize_or_zero().dot(down) > cos;
            if hangs(joint::LEFT_ARM) && hangs(joint::RIGHT_ARM) {
                sum += shoulders_in(frame, chest).normalize_or_zero();
                frames += 1;
            }
        }
        (frames >= rule.frames).then(|| sum.normalize_or(canonical_shoulders()))
    }

    /// The median pitch, in radians below the horizontal from the ankle to the toe, of every foot in
    /// every frame where its heel and its toe are both in contact by the features' rule (low over the
    /// clip's floor, and slow); `None` when fewer than [`MIN_FLAT_FEET`] such feet are found.
    pub fn flat_foot_pitch(&self) -> Option<f32> {
        let floor = Vec3::Y * crate::features::floor_height(self, Quirks::Corrected);
        let mut pitches = Vec::new();
        for f in 1..self.frames() {
            let (now, next) = (self.frame(f - 1), self.frame(f));
            for [heel, toe] in [[0, 1], [2, 3]] {
                let contact = |k: usize| {
                    let j = layout::CONTACT_JOINTS[k];
                    crate::features::in_contact(k, now[j] - floor, next[j] - floor)
                };
                if contact(heel) && contact(toe) {
                    pitches
                        .push(canonical::pitch(now[layout::CONTACT_JOINTS[toe]] - now[layout::CONTACT_JOINTS[heel]]));
                }
            }
        }
        if pitches.len() < MIN_FLAT_FEET {
            return None;
        }
        let middle = pitches.len() / 2;
        Some(*pitches.select_nth_unstable_by(middle, f32::total_cmp).1)
    }

    /// Each bone from the hips out along its own direction at `lengths[j]` (canonical units, indexed
    /// by the bone's child joint; a zero-length bone takes the canonical rest direction). The hips
    /// stay where they are.
    pub fn with_bone_lengths(&self, lengths: &[f32; JOINTS]) -> CanonicalMotion {
        let mut positions = Vec::with_capacity(self.positions.len());
        for f in 0..self.frames() {
            let frame = self.frame(f);
            let start = positions.len();
            positions.extend_from_slice(&frame[..2]);
            for j in 2..JOINTS {
                let p = canonical::PARENTS[j].unwrap_or(1);
                let rest = Vec3::from(canonical::OFFSETS[j]).normalize_or(Vec3::Y);
                let direction = (frame[j] - frame[p]).normalize_or(rest);
                let base = positions[start + p];
                positions.push(base + direction * lengths[j]);
            }
        }
        self.with_positions(positions)
    }

    /// The motion with `rates[f]` radians more turning about +Y between frames f and f + 1, and
    /// none before frame 0: each frame's pose turns about the vertical through its own hips, and
    /// each step of the hips turns with the frame it reaches. So every pose and every step stays
    /// what it was relative to the facing, and the features change in the turning channel alone
    /// (up to the heading filter, and to foot contacts the extra turning makes slide). A walk
    /// comes out walked along a curve; standing, turned on the spot. Frames past `rates` take no
    /// more turning.
    pub fn turned(&self, rates: &[f32]) -> CanonicalMotion {
        let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
        if self.frames() == 0 {
            return self.clone();
        }
        let mut positions = Vec::with_capacity(self.positions.len());
        let (mut yaw, mut root) = (0.0f32, flat(self.frame(0)[joint::HIPS]));
        for f in 0..self.frames() {
            let hips = flat(self.frame(f)[joint::HIPS]);
            if f > 0 {
                yaw += rates.get(f - 1).copied().unwrap_or(0.0);
                root += Quat::from_rotation_y(yaw) * (hips - flat(self.frame(f - 1)[joint::HIPS]));
            }
            let turn = Quat::from_rotation_y(yaw);
            positions.extend(self.frame(f).iter().map(|&p| root + turn * (p - hips)));
        }
        self.with_positions(positions)
    }

    /// The motion with the arms of `donor`: in each frame the arm bones, from the shoulders to the
    /// finger tips, take the donor's directions relative to its torso ([`torso`]), turned into this
    /// motion's torso; every other joint stays this motion's. The donor's frames run from `start`,
    /// forwards and then backwards by turns, for as long as this motion lasts. In one body (the
    /// canonical proportions) every bone keeps its length: a pose this body made with its legs and
    /// one another take made with their arms, at once.
    pub fn with_arms_of(&self, donor: &CanonicalMotion, start: usize) -> CanonicalMotion {
        if donor.frames() == 0 {
            return self.clone();
        }
        let mut positions = self.positions.clone();
        for (f, out) in positions.chunks_exact_mut(JOINTS).enumerate() {
            let theirs = donor.frame(back_and_forth(start + f, donor.frames()));
            let turn = torso(out) * torso(theirs).transpose();
            for j in ARMS {
                let p = canonical::PARENTS[j].unwrap_or(joint::NECK);
                out[j] = out[p] + turn * (theirs[j] - theirs[p]);
            }
        }
        self.with_positions(positions)
    }

    /// The shoulders placed otherwise on the torso: each arm, shoulder to finger tips, moved so that
    /// the bone from Neck1 to its shoulder turns by `turns` (left, right) in the torso's frame
    /// ([`torso`]), frame by frame. The arm's pose and every bone's length stay; only where the
    /// arm hangs from the chest changes. Where a rig's maker puts the shoulder joints on the chest
    /// is the rig's convention, as the hip joints' place was before the pelvis was put in one
    /// shape, and a manifold trained on one studio's rig puts them where that rig has them: on
    /// cmu-daz's two clips on the CMU ASF rig, the left shoulder came back 4.8 cm off, 1.5 cm once
    /// its offset in every frame was taken away (docs/transfer.md, "By motion").
    pub fn with_shoulders_turned(&self, turns: [Quat; 2]) -> CanonicalMotion {
        let mut positions = self.positions.clone();
        let arms = [joint::LEFT_ARM..=joint::LEFT_HAND_INDEX, joint::RIGHT_ARM..=joint::RIGHT_HAND_INDEX];
        for frame in positions.chunks_exact_mut(JOINTS) {
            let frame_of = torso(frame);
            for (turn, arm) in turns.iter().zip(arms.clone()) {
                let bone = frame[*arm.start()] - frame[joint::NECK];
                let shift = frame_of * (*turn * (frame_of.transpose() * bone)) - bone;
                for j in arm {
                    frame[j] += shift;
                }
            }
        }
        self.with_positions(positions)
    }

    /// The motion played backwards: its frames in reverse order. A walk forward becomes one
    /// backward, a left turn a right one, and each foot still stands where it stood, so the feet's
    /// contacts stay planted; what changes is the direction of every motion.
    pub fn reversed(&self) -> CanonicalMotion {
        let positions = self.positions.chunks_exact(JOINTS).rev().flatten().copied().collect();
        self.with_positions(positions)
    }

    /// The motion played `rate` times as fast (above 1, faster), at its own frame time: each frame
    /// interpolated between the two captured frames either side of its time. A walk at 1.2 is a
    /// brisker walk in the same poses, its root covering more ground a frame; at 0.8 a slower one.
    pub fn at_tempo(&self, rate: f32) -> CanonicalMotion {
        let n = self.frames();
        if n < 2 || rate == 1.0 || !(rate > 0.0 && rate.is_finite()) {
            return self.clone();
        }
        let frames = ((n - 1) as f32 / rate).floor() as usize + 1;
        let mut positions = Vec::with_capacity(frames.max(2) * JOINTS);
        for f in 0..frames.max(2) {
            let t = (f as f32 * rate).min((n - 1) as f32);
            let a = (t.floor() as usize).min(n - 2);
            let w = t - a as f32;
            positions.extend(self.frame(a).iter().zip(self.frame(a + 1)).map(|(p, q)| p.lerp(*q, w)));
        }
        self.with_positions(positions)
    }

    /// Left and right swapped and X negated: the motion seen in a mirror.
    pub fn mirrored(&self) -> CanonicalMotion {
        let mut positions = Vec::with_capacity(self.positions.len());
        for f in 0..self.frames() {
            let frame = self.frame(f);
            positions.extend(canonical::MIRROR.iter().map(|&m| frame[m] * Vec3::new(-1.0, 1.0, 1.0)));
        }
        self.with_positions(positions)
    }
}

/// Flat feet (one foot in one frame) that [`CanonicalMotion::flat_foot_pitch`] needs.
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

/// Which frames [`CanonicalMotion::hanging_shoulders`] counts as the arms hanging, and how many it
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
fn shoulders_in(frame: &[Vec3], chest: Mat3) -> Vec3 {
    let to = |arm: usize| chest.transpose() * (frame[arm] - frame[joint::NECK]);
    let (left, right) = (to(joint::LEFT_ARM), to(joint::RIGHT_ARM));
    Vec3::new(0.5 * (left.x - right.x), 0.5 * (left.y + right.y), 0.5 * (left.z + right.z))
}

/// The direction from Neck1 to the shoulders, as [`CanonicalMotion::hanging_shoulders`] measures a
/// clip's, in the canonical body: 20.5° below the line across, the mean of three rigs' hanging arms
/// (Bandai-Namco's 20.2°, over 54 clips of every style; cmu-daz's DAZ rig's 22.3°; the Xia clips'
/// neutral walk on the CMU rig, 19.0°). The canonical skeleton's own rest is a T-pose, whose
/// shoulders sit higher (8.8°) than any capture's with the arms down; CMU subject 16 hangs them at
/// 10.8° and the Xia clips' old man at 4.6°.
pub fn canonical_shoulders() -> Vec3 {
    Vec3::new(0.924, -0.350, -0.153).normalize()
}

/// Turns both shoulders about Neck1 by `turn` in each frame's chest ([`chest`]), the right one by its
/// mirror image: the two shoulders' mean place ([`shoulders_in`]) turns, and each arm moves with its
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
fn ancestors(j: usize) -> impl Iterator<Item = usize> {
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

/// Index `i` of a sequence of `n` played forwards, backwards, forwards…: 0, 1, …, n − 1, n − 2, …, 0, 1, …
fn back_and_forth(i: usize, n: usize) -> usize {
    if n < 2 {
        return 0;
    }
    let k = i % (2 * (n - 1));
    if k < n { k } else { 2 * (n - 1) - k }
}

/// Arm mixing for one clip version: the donor it takes its arms from, if any
/// ([`CanonicalMotion::with_arms_of`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmDonor {
    /// Among the `donors` given to [`arm_donor`].
    pub index: usize,
    /// The donor's mirror image rather than the donor.
    pub mirrored: bool,
    /// Where in the donor to start, as a fraction of its length, in [0, 1).
    pub start: f32,
}

/// Whether a clip version takes another's arms, with probability `fraction`, and whose, all drawn
/// from `seed`: one of `donors` clips other than `own` (its own index among them, if it is one).
pub fn arm_donor(fraction: f32, seed: u64, own: Option<usize>, donors: usize) -> Option<ArmDonor> {
    let others = donors - usize::from(own.is_some_and(|o| o < donors));
    if others == 0 || unit(seed, 1) >= fraction {
        return None;
    }
    let pick = ((unit(seed, 2) * others as f32) as usize).min(others - 1);
    let index = if own.is_some_and(|o| pick >= o) { pick + 1 } else { pick };
    Some(ArmDonor { index, mirrored: unit(seed, 3) < 0.5, start: unit(seed, 4) })
}

/// Whether a clip version plays backwards for reversal augmentation, with probability `fraction`,
/// drawn from `seed`.
pub fn plays_backwards(fraction: f32, seed: u64) -> bool {
    unit(seed, 1) < fraction
}

/// A playback rate drawn by `seed` from [1 / (1 + amount), 1 + amount], evenly in its logarithm, so
/// that as many clips slow down as speed up, and by as much.
pub fn tempo_rate(amount: f32, seed: u64) -> f32 {
    (1.0 + amount).powf(2.0 * unit(seed, 2) - 1.0)
}

/// The turns of the two shoulders for shoulder augmentation
/// ([`CanonicalMotion::with_shoulders_turned`]), drawn from `seed`: each about an axis drawn evenly
/// over the sphere, by an angle drawn evenly from [0, `max_degrees`], left and right on their own.
pub fn shoulder_turns(max_degrees: f32, seed: u64) -> [Quat; 2] {
    std::array::from_fn(|side| {
        let key = 16 + 3 * side as u64;
        let z = 2.0 * unit(seed, key) - 1.0;
        let around = std::f32::consts::TAU * unit(seed, key + 1);
        let flat = (1.0 - z * z).max(0.0).sqrt();
        let axis = Vec3::new(flat * around.cos(), flat * around.sin(), z);
        Quat::from_axis_angle(axis.normalize_or(Vec3::Y), max_degrees.to_radians() * unit(seed, key + 2))
    })
}

/// Canonical bone lengths, each scaled by a factor drawn uniformly from [1 − amount, 1 + amount]
/// by `seed`: a plausible other body for length augmentation. A left bone and its right mirror
/// take the same factor, so the body stays symmetric (a limb is longer on both sides).
pub fn jittered_bone_lengths(amount: f32, seed: u64) -> [f32; JOINTS] {
    std::array::from_fn(|j| {
        // The factor of the bone's left/right pair: the lower of the two joint indices keys it.
        let key = j.min(canonical::MIRROR[j]) as u64;
        canonical::bone_length(j) * (1.0 + amount * (2.0 * unit(seed, key) - 1.0))
    })
}

/// Extra turning for turning augmentation ([`CanonicalMotion::turned`]), radians per frame for
/// `frames` frames `frame_time` seconds apart: a sine wave in time whose period is 2 to 6 s, whose
/// phase is anything and whose peak is `peak` radians per second times a factor in [0, 1], all
/// drawn from `seed`. So one clip turns left and right by turns, at up to `peak`, and clips
/// differ in how fast.
pub fn turning_rates(peak: f32, seed: u64, frames: usize, frame_time: f64) -> Vec<f32> {
    let height = peak * unit(seed, 1) * frame_time as f32;
    let period = 2.0 + 4.0 * f64::from(unit(seed, 2));
    let phase = std::f64::consts::TAU * f64::from(unit(seed, 3));
    (0..frames)
        .map(|f| height * (std::f64::consts::TAU * f as f64 * frame_time / period + phase).sin() as f32)
        .collect()
}

/// A number in [0, 1) from `seed` and `key` (SplitMix64's finaliser).
fn unit(seed: u64, key: u64) -> f32 {
    let mut z = seed ^ key.wrapping_mul(0x9e3779b97f4a7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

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
