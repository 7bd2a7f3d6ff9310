//! Joint names taken apart into a side and words, and the body part the words say.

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

/// A joint name without its namespace: the text after the last `:` (`mixamorig:Hips`) or `|` (a
/// Maya path, `Character|Hips`).
pub fn without_namespace(name: &str) -> &str {
    name.rsplit([':', '|']).next().unwrap_or(name)
}

impl Name {
    /// Splits at separators (`_ . - :` and spaces), at lower-to-upper case changes (`LeftUpLeg`),
    /// and before the last capital of a run (`LHip`); a namespace (`mixamorig:`) is dropped. Digits
    /// stay with their word (`L5`, `Spine01`) and are removed from it afterwards, so that Xsens's
    /// `L5` is no left side.
    pub fn parse(name: &str) -> Name {
        let name = without_namespace(name);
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

    pub(super) fn contains(&self, list: &[&str]) -> bool {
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

    pub(super) fn role(&self) -> Option<Role> {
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
pub(super) enum Role {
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
