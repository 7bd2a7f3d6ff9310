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
//! - an arm is a forearm (Forearm, LowerArm, LowArm, Elbow) with its parent as the upper arm (LeftArm,
//!   upperarm_l, SMPL's L_Shoulder), the first hand (Hand, Wrist) below it, and an index finger or
//!   the hand's next joint;
//! - the head is the head by name, or else the top of a spine whose joints share one name (Rigify's
//!   `spine.006`), or past a Neck that ends the spine; where nothing rises above the joint the arms
//!   leave, the head and the neck are both derived, on in the line of the spine and turning with
//!   that joint; the neck is the deepest Neck above the head (else its parent), the hips the hips (Hips,
//!   Pelvis, Hip) at or above where both legs and the head meet, the chest where the arms leave the
//!   spine, and the spine the joint between the hips and the chest nearest half way;
//! - twist, share, roll, helper, IK, end and nub joints are never chosen, nor the far part of a limb
//!   bone split in two (Rigify's `DEF-thigh.L.001` below `DEF-thigh.L`) or a limb bone's parts
//!   (AdvancedSkeleton's `HipPart1_L`).
//!
//! A built-in map is taken before any of this only where the rig's names and unit both fit it
//! ([`crate::retarget::detect`]).
//!
//! Left and right come from the names (`L`, `Left`, `_l`, `.L`, `Bip01 L`), and are checked against
//! the pose: the left thigh lies on the side that up × forward points to, forward being from the
//! feet to the toes. The up axis is the one from the feet to the head; the unit is the one that
//! makes the leg (thigh plus shin) nearest a human's 85 cm. What cannot be settled is an error that
//! lists the candidates.

use std::collections::BTreeSet;

use glam::Vec3;

use crate::canonical::{JOINTS, NAMES, joint};
use crate::retarget::{JointMap, Source};
use crate::skeleton::Motion;

mod limbs;
mod names;
mod rig;

use limbs::Leg;
pub use names::{Name, Side, without_namespace};
use rig::Rig;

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
                // What the rig gave no joint for, as the map would derive it (a toe past a bare foot).
                Some(Source::Extend) => {
                    out.push_str(&format!("# {name}: derived ({})\n", crate::retarget::derived_how(j)))
                }
                // The index may be left out; the neck, the head and the toes may be too, but a rig that
                // has them should name them.
                None if j == joint::LEFT_HAND_INDEX || j == joint::RIGHT_HAND_INDEX => {
                    out.push_str(&format!("# {name} = \"\"   # optional: derived from the hand when left out\n"))
                }
                None => out.push_str(&format!("{name} = \"\"\n")),
            }
        }
        if !end_sites.is_empty() {
            out.push_str(&format!("\n[end_sites]\n{end_sites}"));
        }
        out
    }
}

/// The canonical joints of a humanoid rig, found from `motion`'s joint names, hierarchy and first
/// frame.
pub fn find(motion: &Motion) -> Result<Found, Unmapped> {
    let rig = Rig::new(motion);
    let mut partial: Vec<Option<Source>> = vec![None; JOINTS - 1];
    let fail = |problem: String, partial: &[Option<Source>]| Unmapped {
        problem,
        partial: partial.to_vec(),
        joints: motion.skeleton.joints.iter().map(|j| j.name.clone()).collect(),
    };
    macro_rules! attempt {
        ($e:expr) => {
            $e.map_err(|problem| fail(problem, &partial))?
        };
    }
    let mut limbs = attempt!(rig.limbs());
    // What is found so far goes into a template, should the rest fail.
    for (first, sources) in rig.limb_sources(&limbs) {
        for (k, source) in sources.into_iter().enumerate() {
            partial[first - 1 + k] = Some(source);
        }
    }
    let uppers = [limbs.arms[0].upper, limbs.arms[1].upper];
    let (head, head_basis) = attempt!(rig.head(uppers));
    let thighs = [limbs.legs[0].thigh, limbs.legs[1].thigh];
    let (hips, hips_basis) = attempt!(rig.hips(thighs, head.joint()));
    let (neck, neck_basis) = attempt!(rig.neck(head, hips));
    let spine = attempt!(rig.spine(hips, neck, uppers));
    let (up, up_sure) = rig.orient(&mut limbs, head);

    let mut bases = vec![Basis::Name; JOINTS - 1];
    let mut set = |j: usize, source: Source, basis: Basis| {
        partial[j - 1] = Some(source);
        bases[j - 1] = basis;
    };
    set(joint::HIPS, rig.source(hips), hips_basis);
    let limb_bases = [limbs.leg_bases[0], limbs.leg_bases[1], limbs.arm_bases[0], limbs.arm_bases[1]];
    for ((first, sources), b) in rig.limb_sources(&limbs).into_iter().zip(limb_bases) {
        for (k, source) in sources.into_iter().enumerate() {
            set(first + k, source, b[k]);
        }
    }
    let spine_basis = if spine.spine == spine.chest { Basis::Derived } else { Basis::Hierarchy };
    set(joint::SPINE, rig.source(spine.chain[spine.spine]), spine_basis);
    set(joint::SPINE + 1, rig.source(spine.chain[spine.chest]), Basis::Hierarchy);
    if spine.no_neck {
        set(joint::NECK, Source::Extend, Basis::Derived);
    } else {
        set(joint::NECK, rig.source(neck), neck_basis);
    }
    set(joint::NECK + 1, rig.end_source(head), head_basis);

    let (unit, unit_cm, length) = unit(&motion.keyed_rest_positions(), &rig.at, &limbs.legs);
    let sources: Vec<Source> = partial.iter().map(|s| s.clone().unwrap_or(Source::Extend)).collect();
    if !one_each(&sources, spine.spine == spine.chest) {
        return Err(fail("two canonical joints fell on the same joint".into(), &partial));
    }
    let confidence = confidence(&bases, up_sure);
    let map = JointMap { name: "auto".into(), unit_cm, sources, up };
    Ok(Found { map, bases, unit, leg_cm: length * unit_cm, confidence })
}

/// Whether no two canonical joints take the same joint of the rig, but the spine and the chest
/// where `shared_spine` says they share one.
fn one_each(sources: &[Source], shared_spine: bool) -> bool {
    let distinct: BTreeSet<&str> =
        sources.iter().filter_map(|s| if let Source::Joint(n) = s { Some(n.as_str()) } else { None }).collect();
    let joints = sources.iter().filter(|s| matches!(s, Source::Joint(_))).count();
    distinct.len() + usize::from(shared_spine) >= joints
}

/// The map's confidence: its least sure joint's, and at most a half where which way is up is in
/// doubt (`up_sure` under 0.8).
fn confidence(bases: &[Basis], up_sure: f32) -> f32 {
    let confidence = bases.iter().map(|b| b.confidence()).fold(1.0, f32::min);
    if up_sure < 0.8 { confidence.min(0.5) } else { confidence }
}

/// The unit, of [`UNITS`], that makes the legs' length nearest a human's: its name, centimetres per
/// unit, and the length in the file's units. The legs are measured in the rest pose with the bones
/// the first frame keys (`rest`), else in the first frame's pose (`pose`) where the rest has no legs.
fn unit(rest: &[Vec3], pose: &[Vec3], legs: &[Leg; 2]) -> (&'static str, f64, f64) {
    let leg_length = |at: &[Vec3]| {
        legs.iter().map(|l| (at[l.calf] - at[l.thigh]).length() + (at[l.foot] - at[l.calf]).length()).sum::<f32>() * 0.5
    };
    let length = f64::from(if leg_length(rest) > 1e-6 { leg_length(rest) } else { leg_length(pose) });
    let (unit, unit_cm) = UNITS
        .iter()
        .copied()
        .min_by(|a, b| (length * a.1 / LEG_CM).ln().abs().total_cmp(&(length * b.1 / LEG_CM).ln().abs()))
        .unwrap_or(UNITS[0]);
    (unit, unit_cm, length)
}

/// `text` for a `#` comment: control characters (a newline in a file name) become `?`, so that it
/// cannot end the comment and add keys to the map.
pub fn comment_safe(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { '?' } else { c }).collect()
}

pub(crate) fn side_word(side: Side) -> &'static str {
    match side {
        Side::Left => "left",
        Side::Right => "right",
    }
}
