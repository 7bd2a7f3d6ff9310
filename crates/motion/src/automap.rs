//! Joint maps found without a file to write: a humanoid rig's canonical joints from its joint names
//! and its hierarchy together, and its up axis and length unit from its pose.
//!
//! Names say what a joint is (thigh, calf, forearm, …) in any of the common conventions, once
//! prefixes, sides and digits are set apart ([`Name`]); the hierarchy says how the joints hang
//! together, and settles what names leave open:
//! - a leg is a calf (Calf, Leg, LowerLeg, Shin, Knee) with its parent as the thigh, whatever that
//!   is called (LeftUpLeg, L_Hip, thigh_l), the first foot (Foot, Ankle) below it, and the first joint
//!   below that as the toe (a second foot below the first, as Second Life's `mFootLeft` below
//!   `mAnkleLeft`, then a toe by name; SMPL's `L_Foot` by place), or the foot's End Site;
//! - an arm is a forearm (Forearm, LowerArm, Elbow) with its parent as the upper arm (LeftArm,
//!   upperarm_l, SMPL's L_Shoulder), the first hand (Hand, Wrist) below it, and an index finger or
//!   the hand's next joint;
//! - the head is the head by name, or else the top of a spine whose joints share one name (Rigify's
//!   `spine.006`); the neck is the deepest Neck above it (else its parent), the hips the hips (Hips,
//!   Pelvis, Hip) at or above where both legs and the head meet, the chest where the arms leave the
//!   spine, and the spine the joint between the hips and the chest nearest half way;
//! - twist, share, roll, helper, IK, end and nub joints are never chosen, nor the far part of a limb
//!   bone split in two (Rigify's `DEF-thigh.L.001` below `DEF-thigh.L`).
//!
//! Left and right come from the names (`L`, `Left`, `_l`, `.L`, `Bip01 L`), and are checked against
//! the pose: the left thigh lies on the side that up × forward points to, forward being from the
//! feet to the toes. The up axis is the one from the feet to the head; the unit is the one that
//! makes the leg (thigh plus shin) nearest a human's 85 cm. What cannot be settled is an error that
//! lists the candidates.

use std::collections::BTreeSet;

use glam::{Quat, Vec3};

use crate::canonical::{JOINTS, NAMES, joint};
use crate::retarget::{JointMap, Source, Up};
use crate::skeleton::{Motion, Pose, Skeleton};

/// A joint name taken apart: its side, and its words without side words and digits, lower case.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Name {
    pub side: Option<Side>,
    pub words: Vec<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Side {
    Left,
    Right,
}

impl Name {
    /// Splits at separators (`_ . - :` and spaces), at lower-to-upper case changes (`LeftUpLeg`),
    /// and before the last capital of a run (`LHip`); a namespace (`mixamorig:`) is dropped. Digits
    /// stay with their word (`L5`, `Spine01`) and are removed from it afterwards, so that Xsens's
    /// `L5` is no left side.
    pub fn parse(name: &str) -> Name {
        let name = name.rsplit([':', '|']).next().unwrap_or(name);
        let chars: Vec<char> = name.chars().collect();
        let mut raw: Vec<String> = Vec::new();
        let mut current = String::new();
        for (i, &c) in chars.iter().enumerate() {
            if !c.is_alphanumeric() {
                if !current.is_empty() {
                    raw.push(std::mem::take(&mut current));
                }
                continue;
            }
            if c.is_uppercase() && !current.is_empty() {
                let previous = chars[i - 1];
                let next_lower = chars.get(i + 1).is_some_and(|n| n.is_lowercase());
                if previous.is_lowercase() || previous.is_numeric() || (previous.is_uppercase() && next_lower) {
                    raw.push(std::mem::take(&mut current));
                }
            }
            current.extend(c.to_lowercase());
        }
        if !current.is_empty() {
            raw.push(current);
        }
        // OptiTrack Motive's `LUArm` and `LFArm` split as `lu arm`, `lf arm`: a side and the
        // letter that says upper or fore, glued before `Arm`.
        for k in 1..raw.len() {
            if raw[k] == "arm"
                && let Some(letter @ ("u" | "f")) =
                    raw[k - 1].strip_prefix('l').or_else(|| raw[k - 1].strip_prefix('r'))
            {
                raw[k] = format!("{letter}arm");
                raw[k - 1].truncate(1);
            }
        }
        let mut side = None;
        let mut words = Vec::new();
        for word in raw {
            let (glued, word) = glued_side(&word);
            match word {
                "l" | "left" | "lft" => side = side.or(Some(Side::Left)),
                "r" | "right" | "rt" | "rgt" => side = side.or(Some(Side::Right)),
                _ => {
                    side = side.or(glued);
                    let letters: String = word.chars().filter(|c| !c.is_numeric()).collect();
                    if !letters.is_empty() {
                        words.push(letters);
                    }
                }
            }
        }
        Name { side, words }
    }

    fn joined(&self) -> String {
        self.words.concat()
    }

    fn has_word(&self, list: &[&str]) -> bool {
        self.words.iter().any(|w| list.contains(&w.as_str()))
    }

    fn contains(&self, list: &[&str]) -> bool {
        let joined = self.joined();
        list.iter().any(|k| joined.contains(k))
    }

    /// A joint no canonical joint is played by: twist and share bones, rolls, helpers, IK targets,
    /// end and nub markers.
    pub fn is_helper(&self) -> bool {
        const WORDS: [&str; 18] = [
            "twist",
            // AdvancedSkeleton's (Maya) `HipPart1_R`, `ShoulderPart2_L`: a limb bone cut in parts.
            "part",
            "share",
            "roll",
            "helper",
            "adjust",
            "corrective",
            "ik",
            "fk",
            "pole",
            "nub",
            "end",
            "site",
            "top",
            "footsteps",
            "dummy",
            "ctrl",
            "jiggle",
        ];
        self.has_word(&WORDS) || self.contains(&["twist", "share", "helper", "nub"])
    }

    fn is_finger(&self) -> bool {
        self.contains(&["thumb", "index", "middle", "ring", "pinky", "pinkie", "little", "finger", "carpal"])
    }

    fn role(&self) -> Option<Role> {
        if self.is_helper() {
            return None;
        }
        let joined = self.joined();
        let has = |k: &str| joined.contains(k);
        Some(if self.is_finger() {
            Role::Finger
        } else if has("forearm")
            || has("lowerarm")
            // Biovision's own example file: `LeftUpArm`, `LeftLowArm`.
            || has("lowarm")
            || has("farm")
            || has("elbow")
            || has("radius")
            || has("ulna")
        {
            Role::Forearm
        } else if has("hand") || has("wrist") {
            Role::Hand
        } else if has("thigh") || has("upleg") || has("upperleg") || has("femur") || (has("hip") && self.side.is_some())
        {
            Role::Thigh
        } else if has("calf")
            || has("lowerleg")
            || has("shin")
            || has("knee")
            || has("tibia")
            || has("fibula")
            || joined.ends_with("leg")
        {
            Role::Calf
        } else if has("toe") || has("ball") {
            Role::Toe
        } else if has("foot") || has("ankle") {
            Role::Foot
        } else if (has("hip") || has("pelvis")) && self.side.is_none() {
            Role::Hips
        } else if has("head") && self.side.is_none() {
            Role::Head
        } else {
            return None;
        })
    }
}

/// Body words a side may be glued to in lower case, as ASF-derived names have them (`lfemur`,
/// `rtibia`, `lhumerus`, `rwrist`).
const BODY: [&str; 30] = [
    "hip", "hipjoint", "thigh", "femur", "upleg", "leg", "knee", "shin", "calf", "tibia", "foot", "ankle", "toe",
    "toes", "ball", "clavicle", "collar", "shoulder", "shldr", "humerus", "arm", "uparm", "forearm", "radius", "elbow",
    "wrist", "hand", "fingers", "thumb", "buttock",
];

/// A word's side glued on in lower case (`lfemur` → left, `femur`), when the rest is a body word.
fn glued_side(word: &str) -> (Option<Side>, &str) {
    for (prefix, side) in [("left", Side::Left), ("right", Side::Right), ("l", Side::Left), ("r", Side::Right)] {
        if let Some(rest) = word.strip_prefix(prefix)
            && BODY.contains(&rest)
        {
            return (Some(side), rest);
        }
    }
    (None, word)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Hips,
    Thigh,
    Calf,
    Foot,
    Toe,
    Head,
    Forearm,
    Hand,
    Finger,
}

/// How a joint was chosen, from the surest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Basis {
    /// Its name says what it is, and its side (if it has one) agrees with the pose.
    Name,
    /// Its place in the hierarchy (the thigh above the calf, the spine half way up).
    Hierarchy,
    /// Its side from the pose alone: its name has none.
    Pose,
    /// Not a joint of the file: derived (the hand extended, the foot's End Site).
    Derived,
    /// Its name's side disagrees with the pose; the name was believed.
    Disputed,
}

impl Basis {
    /// How sure a choice of this basis is, for the map's confidence.
    pub fn confidence(self) -> f32 {
        match self {
            Basis::Name => 1.0,
            Basis::Hierarchy => 0.9,
            Basis::Pose => 0.8,
            Basis::Derived => 0.8,
            Basis::Disputed => 0.4,
        }
    }

    fn word(self) -> &'static str {
        match self {
            Basis::Name => "by name",
            Basis::Hierarchy => "by place",
            Basis::Pose => "side from the pose",
            Basis::Derived => "derived",
            Basis::Disputed => "side disputed by the pose",
        }
    }
}

/// Length units a file may be in, with centimetres per unit.
pub const UNITS: [(&str, f64); 7] = [
    ("centimetres", 1.0),
    ("metres", 100.0),
    ("millimetres", 0.1),
    // MakeHuman's own unit, which its BVH export keeps.
    ("decimetres", 10.0),
    ("inches", 2.54),
    ("feet", 30.48),
    // The CMU database's ASF unit, `length 0.45`: 1/0.45 inches.
    ("CMU units (1/0.45 in)", 5.644),
];

/// A human's leg, thigh plus shin, in centimetres: what the unit is chosen to come nearest.
pub const LEG_CM: f64 = 85.0;

/// A map found automatically, and how it was found.
#[derive(Clone, Debug, PartialEq)]
pub struct Found {
    pub map: JointMap,
    /// Per canonical joint after the reference, how it was chosen.
    pub bases: Vec<Basis>,
    /// The unit's name, and the leg length it implies in centimetres.
    pub unit: &'static str,
    pub leg_cm: f64,
    /// The smallest of the joints' confidences.
    pub confidence: f32,
}

impl Found {
    /// The map as a reader checks it: one line per canonical joint, then the up axis, unit and
    /// confidence.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        for (j, ((name, source), basis)) in NAMES[1..].iter().zip(&self.map.sources).zip(&self.bases).enumerate() {
            let from = match source {
                Source::Joint(s) => format!("{s:?}"),
                Source::Extend => crate::retarget::derived_how(j + 1).into(),
                Source::EndSite(s) => format!("the End Site of {s:?}"),
            };
            out.push_str(&format!("  {name:<16} ← {from} ({})\n", basis.word()));
        }
        out.push_str(&format!(
            "  up {}, unit {} (a leg of {:.0} cm), confidence {:.0} %",
            self.map.up.name(),
            self.unit,
            self.leg_cm,
            100.0 * self.confidence
        ));
        out
    }
}

/// Why a rig could not be mapped: what is missing or ambiguous, with the joints that were candidates,
/// and the map as far as it was found, for a template.
#[derive(Clone, Debug, PartialEq)]
pub struct Unmapped {
    pub problem: String,
    pub partial: Vec<Option<Source>>,
    /// The file's joint names, for the template's reader.
    pub joints: Vec<String>,
}

impl Unmapped {
    /// A joint map to finish by hand: what was found filled in, the rest empty, the problem and the
    /// file's joints as comments.
    pub fn template(&self, source: &str) -> String {
        let source = comment_safe(source);
        let mut out = format!(
            "# Joint map for {source}, to finish by hand: {}.\n# Fill in the empty joints, check the \
             others, set unit_cm (centimetres per BVH unit) and up, and pass this file as --skeleton.\n\
             # The file's joints: {}\nunit_cm = 1.0\nup = \"+y\"\n\n[joints]\n",
            self.problem,
            self.joints.join(", ")
        );
        let mut end_sites = String::new();
        for (j, name) in NAMES.iter().enumerate().skip(1) {
            match &self.partial[j - 1] {
                Some(Source::Joint(s)) => out.push_str(&format!("{name} = {}\n", crate::retarget::toml_string(s))),
                Some(Source::EndSite(s)) => {
                    end_sites.push_str(&format!("{name} = {}\n", crate::retarget::toml_string(s)))
                }
                // The neck may be left out too (a head on the chest), but a rig that has one should name it.
                _ if j != joint::NECK && crate::retarget::DERIVABLE.contains(&j) => {
                    out.push_str(&format!("# {name} = \"\"   # optional: derived from the hand when left out\n"))
                }
                _ => out.push_str(&format!("{name} = \"\"\n")),
            }
        }
        if !end_sites.is_empty() {
            out.push_str(&format!("\n[end_sites]\n{end_sites}"));
        }
        out
    }
}

/// The joints' global positions and rotations in the first frame, the rest pose's where there is no
/// frame.
fn pose(motion: &Motion) -> Pose {
    if motion.frames() == 0 {
        let positions = motion.skeleton.rest_positions();
        return Pose { rotations: vec![Quat::IDENTITY; positions.len()], positions };
    }
    motion.pose(0)
}

/// A leg's joints: the toe is a joint (`Ok`) or the End Site of the foot (`Err`).
struct Leg {
    thigh: usize,
    calf: usize,
    foot: usize,
    toe: Result<usize, usize>,
}

/// An arm's joints: no index where it is to be derived.
struct Arm {
    upper: usize,
    forearm: usize,
    hand: usize,
    index: Option<usize>,
}

struct Rig<'a> {
    skeleton: &'a Skeleton,
    names: Vec<Name>,
    depth: Vec<usize>,
    at: Vec<Vec3>,
    turn: Vec<Quat>,
}

impl Rig<'_> {
    fn name(&self, j: usize) -> &str {
        &self.skeleton.joints[j].name
    }

    fn ancestors(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::successors(self.skeleton.joints[j].parent, |&p| self.skeleton.joints[p].parent)
    }

    fn is_below(&self, j: usize, above: usize) -> bool {
        self.ancestors(j).any(|a| a == above)
    }

    fn helper(&self, j: usize) -> bool {
        self.names[j].is_helper() || self.segment(j)
    }

    /// The far part of a limb bone split in two, named as the near part with a number after it
    /// (Rigify's `DEF-thigh.L.001` below `DEF-thigh.L`): a joint part way along the bone, which no
    /// canonical joint is.
    fn segment(&self, j: usize) -> bool {
        self.names[j].side.is_some() && self.skeleton.joints[j].parent.is_some_and(|p| self.names[p] == self.names[j])
    }

    /// The nearest ancestor that is no helper.
    fn parent(&self, j: usize) -> Option<usize> {
        self.ancestors(j).find(|&a| !self.helper(a))
    }

    fn role(&self, j: usize) -> Option<Role> {
        self.names[j].role()
    }

    /// The leg of shin `calf` (its thigh given where the shin's parent is not it), with how each of
    /// its four joints was found.
    fn leg(&self, thigh: Option<usize>, calf: usize) -> Result<(Leg, [Basis; 4]), String> {
        let thigh = match thigh {
            Some(t) => t,
            None => self.parent(calf).ok_or_else(|| format!("the shin `{}` has no thigh above it", self.name(calf)))?,
        };
        let mut b = [Basis::Hierarchy, Basis::Name, Basis::Name, Basis::Name];
        if self.role(thigh) == Some(Role::Thigh) {
            b[0] = Basis::Name;
        }
        let foot = match self.shallowest("the foot", Some(calf), |j| self.role(j) == Some(Role::Foot))? {
            Some(f) => f,
            None => {
                b[2] = Basis::Hierarchy;
                self.next(calf).ok_or_else(|| format!("nothing below the shin `{}` to be the foot", self.name(calf)))?
            }
        };
        // A second foot on the way to the toe is the ball of the foot: Second Life's `mFootLeft`
        // below `mAnkleLeft`, with `mToeLeft` at the tip beyond it. A second foot off that way (a
        // `LeftFootHeel` beside the toe) is not, and two of them settle nothing.
        let named = self.shallowest("the toe", Some(foot), |j| self.role(j) == Some(Role::Toe))?;
        let ball = self
            .shallowest("the ball of the foot", Some(foot), |j| self.role(j) == Some(Role::Foot))
            .unwrap_or(None)
            .filter(|&b| named.is_none_or(|t| self.is_below(t, b)));
        let toe = match ball.or(named) {
            Some(t) => Ok(t),
            None => match self.next(foot) {
                Some(t) => {
                    b[3] = Basis::Hierarchy;
                    Ok(t)
                }
                None if self.skeleton.joints[foot].end_site.is_some() => {
                    b[3] = Basis::Derived;
                    Err(foot)
                }
                // Nothing below the foot but an end marker (`LeftFoot_End`): its tip is the toe.
                None => match self.skeleton.children(foot).next() {
                    Some(t) => {
                        b[3] = Basis::Hierarchy;
                        Ok(t)
                    }
                    None => return Err(format!("the foot `{}` has no toe joint and no End Site", self.name(foot))),
                },
            },
        };
        Ok((Leg { thigh, calf, foot, toe }, b))
    }

    /// The arm of `forearm`, with how each of its four joints was found.
    fn arm(&self, forearm: usize) -> Result<(Arm, [Basis; 4]), String> {
        let upper = self
            .parent(forearm)
            .ok_or_else(|| format!("the forearm `{}` has no upper arm above it", self.name(forearm)))?;
        let mut b = [Basis::Hierarchy, Basis::Name, Basis::Name, Basis::Name];
        let hand = match self.shallowest("the hand", Some(forearm), |j| self.role(j) == Some(Role::Hand))? {
            Some(h) => h,
            None => {
                b[2] = Basis::Hierarchy;
                self.next(forearm)
                    .ok_or_else(|| format!("nothing below the forearm `{}` to be the hand", self.name(forearm)))?
            }
        };
        let index = self.shallowest("the index finger", Some(hand), |j| self.names[j].contains(&["index"]))?;
        let index = match index.or_else(|| self.numbered_index(hand)) {
            Some(i) => Some(i),
            None => {
                // The hand's next joint where it is no finger (SMPL's `L_Hand` after `L_Wrist`):
                // one finger of five, unnamed, would turn the hand towards it.
                b[3] = Basis::Hierarchy;
                self.next(hand).filter(|&j| self.role(j).is_some_and(|r| r != Role::Finger))
            }
        };
        if index.is_none() {
            b[3] = Basis::Derived;
        }
        Ok((Arm { upper, forearm, hand, index }, b))
    }

    /// The shallowest joints below `root` (or anywhere) that satisfy `pick`; an error names them when
    /// more than one shares the least depth on different branches.
    fn shallowest(
        &self,
        what: &str,
        below: Option<usize>,
        pick: impl Fn(usize) -> bool,
    ) -> Result<Option<usize>, String> {
        let found: Vec<usize> = (0..self.skeleton.len())
            .filter(|&j| below.is_none_or(|b| self.is_below(j, b)) && !self.helper(j) && pick(j))
            .collect();
        let Some(least) = found.iter().map(|&j| self.depth[j]).min() else { return Ok(None) };
        let top: Vec<usize> = found.into_iter().filter(|&j| self.depth[j] == least).collect();
        if top.len() > 1 {
            let names: Vec<String> = top.iter().map(|&j| format!("`{}`", self.name(j))).collect();
            return Err(format!("{what}: {} could each be it", names.join(", ")));
        }
        Ok(top.first().copied())
    }

    /// The index finger of a hand whose fingers are numbered (MakeHuman's `finger1-1.L` to
    /// `finger5-3.L`, 3ds Max Biped's `Bip01 L Finger0` to `Finger4`): the numbers count from the
    /// thumb, from 0 or from 1, so the index is the second number. Each finger is the first joint of
    /// its chain, below a joint not named so (a metacarpal, or the hand).
    fn numbered_index(&self, hand: usize) -> Option<usize> {
        let number = |j: usize| {
            let name = self.name(j).to_lowercase();
            let digits: String =
                name[name.find("finger")? + "finger".len()..].chars().take_while(char::is_ascii_digit).collect();
            digits.parse::<u32>().ok()
        };
        let mut heads: Vec<(u32, usize)> = (0..self.skeleton.len())
            .filter(|&j| self.is_below(j, hand) && !self.helper(j))
            .filter_map(|j| Some((number(j)?, j)))
            .filter(|&(_, j)| self.parent(j).is_none_or(|p| p == hand || number(p).is_none()))
            .collect();
        heads.sort();
        heads.dedup_by_key(|h| h.0);
        (heads.len() >= 4).then(|| heads[1].1)
    }

    /// The first joint below `j` that is no helper, following the branch with the most joints.
    fn next(&self, j: usize) -> Option<usize> {
        let size = |c: usize| (0..self.skeleton.len()).filter(|&d| d == c || self.is_below(d, c)).count();
        let mut frontier: Vec<usize> = self.skeleton.children(j).collect();
        while !frontier.is_empty() {
            let kept: Vec<usize> = frontier.iter().copied().filter(|&c| !self.helper(c)).collect();
            if let Some(&best) = kept.iter().max_by_key(|&&c| (size(c), std::cmp::Reverse(c))) {
                return Some(best);
            }
            frontier = frontier.iter().flat_map(|&c| self.skeleton.children(c)).collect();
        }
        None
    }
}

/// The canonical joints of a humanoid rig, found from `motion`'s joint names, hierarchy and first
/// frame.
pub fn find(motion: &Motion) -> Result<Found, Unmapped> {
    let skeleton = &motion.skeleton;
    let names: Vec<Name> = skeleton.joints.iter().map(|j| Name::parse(&j.name)).collect();
    let mut depth = vec![0usize; skeleton.len()];
    for (j, joint) in skeleton.joints.iter().enumerate() {
        depth[j] = joint.parent.map_or(0, |p| depth[p] + 1);
    }
    let Pose { positions: at, rotations: turn } = pose(motion);
    let rig = Rig { skeleton, names, depth, at, turn };
    let mut partial: Vec<Option<Source>> = vec![None; JOINTS - 1];
    let mut bases = vec![Basis::Name; JOINTS - 1];
    let fail = |problem: String, partial: &[Option<Source>]| Unmapped {
        problem,
        partial: partial.to_vec(),
        joints: skeleton.joints.iter().map(|j| j.name.clone()).collect(),
    };
    macro_rules! attempt {
        ($e:expr) => {
            match $e {
                Ok(v) => v,
                Err(problem) => return Err(fail(problem, &partial)),
            }
        };
    }
    let mut set = |partial: &mut Vec<Option<Source>>, j: usize, source: Source, basis: Basis| {
        partial[j - 1] = Some(source);
        bases[j - 1] = bases[j - 1].max(basis);
    };
    let joint_source = |j: usize| Source::Joint(rig.name(j).to_string());
    let role = |j: usize| rig.names[j].role();
    let side = |j: usize| rig.names[j].side;

    // Legs and arms, each side by name first; two side-less candidates are told apart by the pose
    // below, once up and forward are known.
    let limb = |role_wanted: Role, what: &str| -> Result<[Option<usize>; 2], String> {
        let mut out = [None, None];
        for (k, s) in [Side::Left, Side::Right].into_iter().enumerate() {
            out[k] = rig.shallowest(&format!("the {} {what}", side_word(s)), None, |j| {
                role(j) == Some(role_wanted) && side(j) == Some(s)
            })?;
        }
        if out.iter().all(Option::is_none) {
            let loose: Vec<usize> =
                (0..skeleton.len()).filter(|&j| !rig.helper(j) && role(j) == Some(role_wanted)).collect();
            let least = loose.iter().map(|&j| rig.depth[j]).min();
            let top: Vec<usize> = loose.into_iter().filter(|&j| Some(rig.depth[j]) == least).collect();
            if top.len() == 2 {
                out = [Some(top[0]), Some(top[1])];
            }
        }
        Ok(out)
    };
    let mut calves = attempt!(limb(Role::Calf, "shin (Calf, Leg, LowerLeg, Shin or Knee)"));
    // A shin by name that hangs from where both legs meet is the thigh, and the shin is the next
    // one below it: SOMA names its thigh `LeftLeg` and its shin `LeftShin`.
    let mut thighs = [None, None];
    if let [Some(left), Some(right)] = calves {
        for (k, (calf, other)) in [(left, right), (right, left)].into_iter().enumerate() {
            let pelvis = rig.parent(calf).is_some_and(|p| rig.is_below(other, p));
            let below =
                rig.shallowest("the shin", Some(calf), |j| role(j) == Some(Role::Calf) && side(j) == side(calf));
            if pelvis && let Ok(Some(shin)) = below {
                thighs[k] = Some(calf);
                calves[k] = Some(shin);
            }
        }
    }
    let forearms = attempt!(limb(Role::Forearm, "forearm (Forearm, LowerArm, LowArm or Elbow)"));
    for (k, s) in [Side::Left, Side::Right].into_iter().enumerate() {
        if calves[k].is_none() {
            return Err(fail(
                format!("no {} shin (Calf, Leg, LowerLeg, Shin or Knee) among the joints", side_word(s)),
                &partial,
            ));
        }
        if forearms[k].is_none() {
            return Err(fail(
                format!("no {} forearm (Forearm, LowerArm, LowArm or Elbow) among the joints", side_word(s)),
                &partial,
            ));
        }
    }

    // The sources a leg and an arm give, from the thigh and the upper arm down.
    let leg_sources = |l: &Leg| {
        let toe = match l.toe {
            Ok(t) => joint_source(t),
            Err(foot) => Source::EndSite(rig.name(foot).to_string()),
        };
        [joint_source(l.thigh), joint_source(l.calf), joint_source(l.foot), toe]
    };
    let arm_sources = |a: &Arm| {
        let index = a.index.map_or(Source::Extend, joint_source);
        [joint_source(a.upper), joint_source(a.forearm), joint_source(a.hand), index]
    };
    let (left_leg, lb) = attempt!(rig.leg(thighs[0], calves[0].unwrap_or_default()));
    let (right_leg, rb) = attempt!(rig.leg(thighs[1], calves[1].unwrap_or_default()));
    let (left_arm, la) = attempt!(rig.arm(forearms[0].unwrap_or_default()));
    let (right_arm, ra) = attempt!(rig.arm(forearms[1].unwrap_or_default()));
    if left_leg.thigh == right_leg.thigh || left_arm.upper == right_arm.upper {
        return Err(fail("the two legs or the two arms share a joint".into(), &partial));
    }
    // What is found so far goes into a template, should the rest fail.
    let limbs = [
        (joint::LEFT_UP_LEG, leg_sources(&left_leg)),
        (joint::RIGHT_UP_LEG, leg_sources(&right_leg)),
        (joint::LEFT_ARM, arm_sources(&left_arm)),
        (joint::RIGHT_ARM, arm_sources(&right_arm)),
    ];
    for (first, sources) in limbs {
        for (k, source) in sources.into_iter().enumerate() {
            partial[first - 1 + k] = Some(source);
        }
    }
    let common = |a: usize, b: usize| -> Option<usize> {
        std::iter::once(a).chain(rig.ancestors(a)).find(|&x| x == b || rig.is_below(b, x))
    };
    // The head by name, else the top of the spine where the spine's joints share one name: from
    // where the arms part, up the one child named as its parent each time (Rigify's `spine.003` to
    // `spine.006`).
    let spine_top = || {
        let start = common(left_arm.upper, right_arm.upper)?;
        let mut top = start;
        loop {
            let up: Vec<usize> = skeleton
                .children(top)
                .filter(|&c| !rig.helper(c) && side(c).is_none() && rig.names[c] == rig.names[top])
                .collect();
            match up[..] {
                [c] => top = c,
                _ => break,
            }
        }
        (top != start).then_some(top)
    };
    // Else the End Site of a neck that ends the spine: older Poser and Biovision files (three.js's
    // `pirouette.bvh`) stop at `neck`, the top of the head its End Site.
    // Or an end joint that is the neck's only child (`neck_End`), as a foot's can be its toe.
    let neck_end = || {
        let start = common(left_arm.upper, right_arm.upper)?;
        (0..skeleton.len())
            .filter(|&j| {
                !rig.helper(j)
                    && side(j).is_none()
                    && rig.names[j].contains(&["neck"])
                    && (j == start || rig.is_below(j, start))
            })
            .find_map(|j| {
                let children: Vec<usize> = skeleton.children(j).collect();
                match children[..] {
                    [] if skeleton.joints[j].end_site.is_some() => Some(Err(j)),
                    [end] if rig.helper(end) && skeleton.children(end).next().is_none() => Some(Ok(end)),
                    _ => None,
                }
            })
    };
    // The head is a joint (`Ok`) or the End Site of one (`Err`), as the toe is.
    let head = attempt!(rig.shallowest("the head", None, |j| role(j) == Some(Role::Head)));
    let (head, head_basis) = match head {
        Some(h) => (Ok(h), Basis::Name),
        None => match (spine_top(), neck_end()) {
            (Some(h), _) => (Ok(h), Basis::Hierarchy),
            (None, Some(Ok(end))) => (Ok(end), Basis::Hierarchy),
            (None, Some(Err(n))) => (Err(n), Basis::Derived),
            (None, None) => {
                return Err(fail(
                    "no head among the joints: none is named Head, the spine above the arms has no chain of \
                     joints named alike (as Rigify's spine.004 to spine.006) whose top would be it, and no neck \
                     ends in an End Site or an end joint"
                        .into(),
                    &partial,
                ));
            }
        },
    };
    let head_joint = head.unwrap_or_else(|n| n);

    // Hips: at or above where the legs and the head meet, a hips joint by name if there is one.
    let meet = common(left_leg.thigh, right_leg.thigh).and_then(|m| common(m, head_joint));
    let Some(meet) = meet else {
        return Err(fail("the legs and the head share no joint above them".into(), &partial));
    };
    let hips = std::iter::once(meet).chain(rig.ancestors(meet)).find(|&j| role(j) == Some(Role::Hips));
    let (hips, hips_basis) = match hips {
        Some(h) => (h, Basis::Name),
        None => (meet, Basis::Hierarchy),
    };
    // Neck: the deepest joint above the head with Neck in its name (twist bones too: iClone's neck is
    // NeckTwist01/02), else the head's parent; the neck itself where its End Site is the head.
    let neck = match head {
        Ok(head) => rig.ancestors(head).take_while(|&a| a != hips).find(|&a| rig.names[a].contains(&["neck"])),
        Err(neck) => Some(neck),
    };
    let (neck, neck_basis) = match neck.or_else(|| rig.parent(head_joint).filter(|&p| p != hips)) {
        Some(n) if rig.names[n].contains(&["neck"]) => (n, Basis::Name),
        Some(n) => (n, Basis::Hierarchy),
        None => return Err(fail(format!("no joint between the hips `{}` and the head", rig.name(hips)), &partial)),
    };
    // A rig whose head sits on the joint the arms leave (the Emotional Body Motion captures' `Spine`
    // → `Head`) has no neck: that joint is the chest, and the neck is derived between it and the head.
    let no_neck = !rig.names[neck].contains(&["neck"]) && common(left_arm.upper, right_arm.upper) == Some(neck);
    // The spine: the joints between the hips and the neck, lowest first.
    let mut chain: Vec<usize> = rig.ancestors(neck).take_while(|&a| a != hips).filter(|&a| !rig.helper(a)).collect();
    chain.reverse();
    if no_neck {
        chain.push(neck);
    }
    if chain.is_empty() {
        return Err(fail(
            format!("no spine joint between the hips `{}` and the neck `{}`", rig.name(hips), rig.name(neck)),
            &partial,
        ));
    }
    let branch = |upper: usize| chain.iter().rposition(|&c| rig.is_below(upper, c));
    let chest = match (branch(left_arm.upper), branch(right_arm.upper)) {
        (Some(a), Some(b)) => a.max(b),
        _ => chain.len() - 1,
    };
    let middle = (rig.at[hips] + rig.at[chain[chest]]) * 0.5;
    let spine = (0..chest)
        .min_by(|&a, &b| (rig.at[chain[a]] - middle).length().total_cmp(&(rig.at[chain[b]] - middle).length()))
        .unwrap_or(chest);

    // Up, forward and left from the pose.
    let toe_at = |l: &Leg| match l.toe {
        Ok(t) => rig.at[t],
        Err(foot) => rig.at[foot] + rig.turn[foot] * skeleton.joints[foot].end_site.unwrap_or(Vec3::ZERO),
    };
    let feet = (rig.at[left_leg.foot] + rig.at[right_leg.foot]) * 0.5;
    let head_at = match head {
        Ok(h) => rig.at[h],
        Err(n) => rig.at[n] + rig.turn[n] * skeleton.joints[n].end_site.unwrap_or(Vec3::ZERO),
    };
    let rise = head_at - feet;
    let up = Up::nearest(rise);
    let up_v = up.axis();
    let toward = (toe_at(&left_leg) - rig.at[left_leg.foot]) + (toe_at(&right_leg) - rig.at[right_leg.foot]);
    let forward = (toward - up_v * toward.dot(up_v)).normalize_or_zero();
    let left_v = up_v.cross(forward);
    let mut legs = [left_leg, right_leg];
    let mut arms = [left_arm, right_arm];
    let mut leg_b = [lb, rb];
    let mut arm_b = [la, ra];
    let named = |j: usize| side(j).is_some();
    let swapped = |a: Vec3, b: Vec3| (a - b).dot(left_v) < 0.0;
    if forward != Vec3::ZERO {
        let leg_wrong = swapped(rig.at[legs[0].thigh], rig.at[legs[1].thigh]);
        let arm_wrong = swapped(rig.at[arms[0].upper], rig.at[arms[1].upper]);
        if !named(legs[0].calf) && leg_wrong {
            legs.swap(0, 1);
            leg_b.swap(0, 1);
        }
        if !named(arms[0].forearm) && arm_wrong {
            arms.swap(0, 1);
            arm_b.swap(0, 1);
        }
        for (b, name_side, wrong) in
            [(&mut leg_b, named(legs[0].calf), leg_wrong), (&mut arm_b, named(arms[0].forearm), arm_wrong)]
        {
            let basis = match (name_side, wrong) {
                (false, _) => Basis::Pose,
                (true, true) => Basis::Disputed,
                (true, false) => Basis::Name,
            };
            for side in b.iter_mut() {
                for x in side.iter_mut() {
                    *x = (*x).max(basis);
                }
            }
        }
    }

    set(&mut partial, joint::HIPS, joint_source(hips), hips_basis);
    let limbs = [
        (joint::LEFT_UP_LEG, leg_sources(&legs[0]), leg_b[0]),
        (joint::RIGHT_UP_LEG, leg_sources(&legs[1]), leg_b[1]),
        (joint::LEFT_ARM, arm_sources(&arms[0]), arm_b[0]),
        (joint::RIGHT_ARM, arm_sources(&arms[1]), arm_b[1]),
    ];
    for (first, sources, b) in limbs {
        for (k, source) in sources.into_iter().enumerate() {
            set(&mut partial, first + k, source, b[k]);
        }
    }
    let spine_basis = if spine == chest { Basis::Derived } else { Basis::Hierarchy };
    set(&mut partial, joint::SPINE, joint_source(chain[spine]), spine_basis);
    set(&mut partial, joint::SPINE + 1, joint_source(chain[chest]), Basis::Hierarchy);
    if no_neck {
        set(&mut partial, joint::NECK, Source::Extend, Basis::Derived);
    } else {
        set(&mut partial, joint::NECK, joint_source(neck), neck_basis);
    }
    let head_source = match head {
        Ok(h) => joint_source(h),
        Err(n) => Source::EndSite(rig.name(n).to_string()),
    };
    set(&mut partial, joint::NECK + 1, head_source, head_basis);

    // The unit from the leg's length in the rest pose, with the bones the first frame keys (the
    // first frame's pose where the rest has no legs).
    let rest = motion.keyed_rest_positions();
    let leg_length = |at: &[Vec3]| {
        legs.iter().map(|l| (at[l.calf] - at[l.thigh]).length() + (at[l.foot] - at[l.calf]).length()).sum::<f32>() * 0.5
    };
    let length = f64::from(if leg_length(&rest) > 1e-6 { leg_length(&rest) } else { leg_length(&rig.at) });
    let (unit, unit_cm) = UNITS
        .iter()
        .copied()
        .min_by(|a, b| (length * a.1 / LEG_CM).ln().abs().total_cmp(&(length * b.1 / LEG_CM).ln().abs()))
        .unwrap_or(UNITS[0]);

    let sources: Vec<Source> = partial.iter().map(|s| s.clone().unwrap_or(Source::Extend)).collect();
    let distinct: BTreeSet<&str> =
        sources.iter().filter_map(|s| if let Source::Joint(n) = s { Some(n.as_str()) } else { None }).collect();
    let joints = sources.iter().filter(|s| matches!(s, Source::Joint(_))).count();
    if distinct.len() + usize::from(spine == chest) < joints {
        return Err(fail("two canonical joints fell on the same joint".into(), &partial));
    }
    let up_sure = rise.abs().max_element() / rise.length().max(1e-9);
    let mut confidence = bases.iter().map(|b| b.confidence()).fold(1.0, f32::min);
    if up_sure < 0.8 {
        confidence = confidence.min(0.5);
    }
    let map = JointMap { name: "auto".into(), unit_cm, sources, up };
    Ok(Found { map, bases, unit, leg_cm: length * unit_cm, confidence })
}

/// `text` for a `#` comment: control characters (a newline in a file name) become `?`, so that it
/// cannot end the comment and add keys to the map.
pub fn comment_safe(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { '?' } else { c }).collect()
}

fn side_word(side: Side) -> &'static str {
    match side {
        Side::Left => "left",
        Side::Right => "right",
    }
}
