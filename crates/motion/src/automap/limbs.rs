//! The legs and arms of a rig: each side by name, the joints of each limb by name or place.

use super::names::{Role, Side};
use super::rig::{End, Rig};
use super::{Basis, side_word};
use crate::canonical::joint;
use crate::retarget::Source;

/// A leg's joints: the toe is a joint, the End Site of the foot, or past a foot that ends the leg.
pub(super) struct Leg {
    pub thigh: usize,
    pub calf: usize,
    pub foot: usize,
    pub toe: End,
}

/// An arm's joints: no index where it is to be derived.
pub(super) struct Arm {
    pub upper: usize,
    pub forearm: usize,
    pub hand: usize,
    pub index: Option<usize>,
}

/// The two legs and the two arms, left first, each joint with how it was found.
pub(super) struct Limbs {
    pub legs: [Leg; 2],
    pub arms: [Arm; 2],
    pub leg_bases: [[Basis; 4]; 2],
    pub arm_bases: [[Basis; 4]; 2],
}

impl Rig<'_> {
    /// The shallowest joint of `role` on each side, by name; where no joint of it names a side, the
    /// two side-less ones at the least depth, which the pose tells apart later.
    fn paired(&self, role: Role, what: &str) -> Result<[Option<usize>; 2], String> {
        let mut out = [None, None];
        for (k, s) in [Side::Left, Side::Right].into_iter().enumerate() {
            out[k] = self.shallowest(&format!("the {} {what}", side_word(s)), None, |j| {
                self.role(j) == Some(role) && self.side(j) == Some(s)
            })?;
        }
        if out.iter().all(Option::is_none) {
            let loose: Vec<usize> =
                (0..self.skeleton.len()).filter(|&j| !self.helper(j) && self.role(j) == Some(role)).collect();
            let least = loose.iter().map(|&j| self.depth[j]).min();
            let top: Vec<usize> = loose.into_iter().filter(|&j| Some(self.depth[j]) == least).collect();
            if top.len() == 2 {
                out = [Some(top[0]), Some(top[1])];
            }
        }
        Ok(out)
    }

    /// The legs and arms, each side by name first; two side-less ones are told apart by the pose in
    /// [`Rig::orient`].
    pub(super) fn limbs(&self) -> Result<Limbs, String> {
        const SHIN: &str = "shin (Calf, Leg, LowerLeg, Shin or Knee)";
        const FOREARM: &str = "forearm (Forearm, LowerArm, LowArm or Elbow)";
        let mut calves = self.paired(Role::Calf, SHIN)?;
        // A shin by name that hangs from where both legs meet is the thigh, and the shin is the next
        // one below it: SOMA names its thigh `LeftLeg` and its shin `LeftShin`.
        let mut thighs = [None, None];
        if let [Some(left), Some(right)] = calves {
            for (k, (calf, other)) in [(left, right), (right, left)].into_iter().enumerate() {
                let pelvis = self.parent(calf).is_some_and(|p| self.is_below(other, p));
                let below = self.shallowest("the shin", Some(calf), |j| {
                    self.role(j) == Some(Role::Calf) && self.side(j) == self.side(calf)
                });
                if pelvis && let Ok(Some(shin)) = below {
                    thighs[k] = Some(calf);
                    calves[k] = Some(shin);
                }
            }
        }
        let forearms = self.paired(Role::Forearm, FOREARM)?;
        for (k, s) in [Side::Left, Side::Right].into_iter().enumerate() {
            if calves[k].is_none() {
                return Err(format!("no {} {SHIN} among the joints", side_word(s)));
            }
            if forearms[k].is_none() {
                return Err(format!("no {} {FOREARM} among the joints", side_word(s)));
            }
        }
        let (left_leg, lb) = self.leg(thighs[0], calves[0].unwrap_or_default())?;
        let (right_leg, rb) = self.leg(thighs[1], calves[1].unwrap_or_default())?;
        let (left_arm, la) = self.arm(forearms[0].unwrap_or_default())?;
        let (right_arm, ra) = self.arm(forearms[1].unwrap_or_default())?;
        if left_leg.thigh == right_leg.thigh || left_arm.upper == right_arm.upper {
            return Err("the two legs or the two arms share a joint".into());
        }
        Ok(Limbs { legs: [left_leg, right_leg], arms: [left_arm, right_arm], leg_bases: [lb, rb], arm_bases: [la, ra] })
    }

    /// The sources of the four limbs, from the thigh and the upper arm down, each after the canonical
    /// joint it starts at.
    pub(super) fn limb_sources(&self, limbs: &Limbs) -> [(usize, [Source; 4]); 4] {
        let leg = |l: &Leg| [self.source(l.thigh), self.source(l.calf), self.source(l.foot), self.end_source(l.toe)];
        let arm = |a: &Arm| {
            let index = a.index.map_or(Source::Extend, |i| self.source(i));
            [self.source(a.upper), self.source(a.forearm), self.source(a.hand), index]
        };
        [
            (joint::LEFT_UP_LEG, leg(&limbs.legs[0])),
            (joint::RIGHT_UP_LEG, leg(&limbs.legs[1])),
            (joint::LEFT_ARM, arm(&limbs.arms[0])),
            (joint::RIGHT_ARM, arm(&limbs.arms[1])),
        ]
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
        let (toe, toe_basis) = self.toe(foot)?;
        b[3] = toe_basis;
        Ok((Leg { thigh, calf, foot, toe }, b))
    }

    /// The toe of `foot`, and how it was found.
    fn toe(&self, foot: usize) -> Result<(End, Basis), String> {
        // A second foot on the way to the toe is the ball of the foot: Second Life's `mFootLeft`
        // below `mAnkleLeft`, with `mToeLeft` at the tip beyond it. A second foot off that way (a
        // `LeftFootHeel` beside the toe) is not, and two of them settle nothing.
        let named = self.shallowest("the toe", Some(foot), |j| self.role(j) == Some(Role::Toe))?;
        let ball = self
            .shallowest("the ball of the foot", Some(foot), |j| self.role(j) == Some(Role::Foot))
            .unwrap_or(None)
            .filter(|&b| named.is_none_or(|t| self.is_below(t, b)));
        // A joint found as the toe that sits at the ankle (a zero-length end marker, as some
        // writers add below a leaf) says nothing of where the toe is: its End Site is the toe
        // where that reaches out, and the toe is derived where it does not.
        let toe_at = |t: usize, basis: Basis| {
            if !self.at_parent(t) {
                (End::Joint(t), basis)
            } else if self.skeleton.joints[t].end_site.is_some() && !self.stub(t) {
                (End::Site(t), Basis::Derived)
            } else {
                (End::Past(foot), Basis::Derived)
            }
        };
        Ok(match ball.or(named) {
            Some(t) => toe_at(t, Basis::Name),
            None => match self.next(foot) {
                Some(t) => toe_at(t, Basis::Hierarchy),
                None if self.skeleton.joints[foot].end_site.is_some() && !self.stub(foot) => {
                    (End::Site(foot), Basis::Derived)
                }
                // Nothing below the foot but an end marker (`LeftFoot_End`): its tip is the toe.
                None => match self.skeleton.children(foot).next() {
                    Some(t) => toe_at(t, Basis::Hierarchy),
                    // A foot with nothing below it but an End Site at its own place (as a writer
                    // gives a bare leaf) or not even that: the toe is derived.
                    None => (End::Past(foot), Basis::Derived),
                },
            },
        })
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
                b[3] = Basis::Hierarchy;
                self.past_hand(forearm, hand)
            }
        };
        if index.is_none() {
            b[3] = Basis::Derived;
        }
        Ok((Arm { upper, forearm, hand, index }, b))
    }

    /// The hand's next joint away from it, standing for the index where no finger is named so:
    /// SMPL's `L_Hand` after `L_Wrist`. Joints where the hand is are walked past, as they give it no
    /// direction: the ASF rigs' `lhand` (CMU's `LeftFingerBase`) to `lfingers`, which as the one
    /// bone below is the fingers' (CMU's `LeftHandIndex1`); an end joint at a zero-length End
    /// Site's place leaves nothing, and the index is derived. Otherwise a finger is no index: one of
    /// five, unnamed, would turn the hand towards it.
    fn past_hand(&self, forearm: usize, hand: usize) -> Option<usize> {
        let reach = (self.at[hand] - self.at[forearm]).length();
        let mut next = self.next(hand)?;
        while (self.at[next] - self.at[hand]).length() <= 1e-3 * reach {
            next = self.next(next)?;
        }
        let alone = self.parent(next).is_some_and(|p| p != hand && self.skeleton.children(p).count() == 1);
        match self.role(next)? {
            Role::Finger if !alone => None,
            _ => Some(next),
        }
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
}
