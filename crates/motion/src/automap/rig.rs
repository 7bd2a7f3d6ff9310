//! A rig as the mapper reads it, and the steps that find its head, hips, neck and spine and set it
//! upright.

use glam::{Quat, Vec3};

use super::Basis;
use super::limbs::{Leg, Limbs};
use super::names::{Name, Role, Side};
use crate::retarget::{Source, Up};
use crate::skeleton::{Motion, Pose, Skeleton};

/// The joints' global positions and rotations in the first frame, the rest pose's where there is no
/// frame.
fn pose(motion: &Motion) -> Pose {
    if motion.frames() == 0 {
        let positions = motion.skeleton.rest_positions();
        return Pose { rotations: vec![Quat::IDENTITY; positions.len()], positions };
    }
    motion.pose(0)
}

/// Where a chain of the rig ends: at a joint, at the End Site of one, or past a joint that has
/// neither a child nor an End Site (a bare leaf), where the canonical joint is derived.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum End {
    Joint(usize),
    Site(usize),
    Past(usize),
}

impl End {
    /// The joint it is, or the one whose End Site it is or that it lies past.
    pub(super) fn joint(self) -> usize {
        match self {
            End::Joint(j) | End::Site(j) | End::Past(j) => j,
        }
    }
}

/// The spine from the hips to the neck, lowest first, and which of its joints play the canonical
/// spine and chest. A rig whose head sits on the joint the arms leave has no neck: that joint ends
/// the chain as the chest, and the neck is derived.
pub(super) struct Spine {
    pub chain: Vec<usize>,
    pub spine: usize,
    pub chest: usize,
    pub no_neck: bool,
}

/// A skeleton as the mapper reads it: each joint's name taken apart, its depth, and where it is and
/// how it is turned in the first frame.
pub(super) struct Rig<'a> {
    pub skeleton: &'a Skeleton,
    pub names: Vec<Name>,
    pub depth: Vec<usize>,
    pub at: Vec<Vec3>,
    pub turn: Vec<Quat>,
}

impl<'a> Rig<'a> {
    pub(super) fn new(motion: &'a Motion) -> Rig<'a> {
        let skeleton = &motion.skeleton;
        let names = skeleton.joints.iter().map(|j| Name::parse(&j.name)).collect();
        let mut depth = vec![0usize; skeleton.len()];
        for (j, joint) in skeleton.joints.iter().enumerate() {
            depth[j] = joint.parent.map_or(0, |p| depth[p] + 1);
        }
        let Pose { positions: at, rotations: turn } = pose(motion);
        Rig { skeleton, names, depth, at, turn }
    }
}

impl Rig<'_> {
    pub(super) fn name(&self, j: usize) -> &str {
        &self.skeleton.joints[j].name
    }

    pub(super) fn ancestors(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        self.skeleton.ancestors(j)
    }

    pub(super) fn is_below(&self, j: usize, above: usize) -> bool {
        self.skeleton.is_below(j, above)
    }

    pub(super) fn helper(&self, j: usize) -> bool {
        self.names[j].is_helper() || self.segment(j)
    }

    /// The far part of a limb bone split in two, named as the near part with a number after it
    /// (Rigify's `DEF-thigh.L.001` below `DEF-thigh.L`): a joint part way along the bone, which no
    /// canonical joint is.
    fn segment(&self, j: usize) -> bool {
        self.names[j].side.is_some() && self.skeleton.joints[j].parent.is_some_and(|p| self.names[p] == self.names[j])
    }

    /// The nearest ancestor that is no helper.
    pub(super) fn parent(&self, j: usize) -> Option<usize> {
        self.ancestors(j).find(|&a| !self.helper(a))
    }

    pub(super) fn role(&self, j: usize) -> Option<Role> {
        self.names[j].role()
    }

    pub(super) fn side(&self, j: usize) -> Option<Side> {
        self.names[j].side
    }

    pub(super) fn source(&self, j: usize) -> Source {
        Source::Joint(self.name(j).to_string())
    }

    /// Where joint `j` ends: its End Site in the first frame, else the joint itself.
    fn tip(&self, j: usize) -> Vec3 {
        self.at[j] + self.turn[j] * self.skeleton.joints[j].end_site.unwrap_or(Vec3::ZERO)
    }

    /// The lowest joint that both `a` and `b` are at or below.
    fn common(&self, a: usize, b: usize) -> Option<usize> {
        std::iter::once(a).chain(self.ancestors(a)).find(|&x| x == b || self.is_below(b, x))
    }

    /// The head, a joint, the End Site of one or past a neck that ends the rig, as the toe is, and how
    /// it was found: by name, else the top of the spine where the spine's joints share one name, else
    /// the End Site or end joint of a neck that ends the spine, or what lies past it where it ends
    /// with neither, else past the top of a spine that ends where the arms part. `uppers` are the
    /// two upper arms.
    pub(super) fn head(&self, uppers: [usize; 2]) -> Result<(End, Basis), String> {
        if let Some(h) = self.shallowest("the head", None, |j| self.role(j) == Some(Role::Head))? {
            return Ok((End::Joint(h), Basis::Name));
        }
        let start = self.common(uppers[0], uppers[1]);
        match (start.and_then(|s| self.spine_top(s)), start.and_then(|s| self.neck_end(s))) {
            (Some(h), _) => Ok((End::Joint(h), Basis::Hierarchy)),
            (None, Some(end @ End::Joint(_))) => Ok((end, Basis::Hierarchy)),
            (None, Some(end)) => Ok((end, Basis::Derived)),
            // Nothing rises above where the arms part: the spine ends there, and the head is
            // derived past it with the neck (an OpenSim-style rig, whose torso carries the arms).
            (None, None) if let Some(top) = start.filter(|&s| self.ends_at_the_arms(s, uppers)) => {
                Ok((End::Past(top), Basis::Derived))
            }
            (None, None) => Err("no head among the joints: none is named Head, the spine above the arms has no chain \
                 of joints named alike (as Rigify's spine.004 to spine.006) whose top would be it, and no joint \
                 named Neck ends the spine"
                .into()),
        }
    }

    /// Whether the spine ends at `top`, where the arms part: every joint below it but the helpers
    /// and joints of one side (a breast bone, a shoulder pad) is on the way to an arm.
    fn ends_at_the_arms(&self, top: usize, uppers: [usize; 2]) -> bool {
        let toward_arm = |c: usize| uppers.iter().any(|&u| u == c || self.is_below(u, c));
        self.skeleton.children(top).all(|c| toward_arm(c) || self.helper(c) || self.side(c).is_some())
    }

    /// The canonical joint that `end` plays: a joint, an End Site, or derived past the joint.
    pub(super) fn end_source(&self, end: End) -> Source {
        match end {
            End::Joint(j) => self.source(j),
            End::Site(j) => Source::EndSite(self.name(j).to_string()),
            End::Past(_) => Source::Extend,
        }
    }

    /// Whether joint `j`'s End Site is a stub, under a twentieth of the bone into `j` long (or none
    /// at all): one at the joint's own place, as writers give a leaf that had none, says nothing of
    /// where a toe or a head is.
    pub(super) fn stub(&self, j: usize) -> bool {
        let bone = self.parent(j).map_or(0.0, |p| (self.at[j] - self.at[p]).length());
        self.skeleton.joints[j].end_site.is_none_or(|e| e.length() < 0.05 * bone || e == Vec3::ZERO)
    }

    /// Whether joint `j` sits where its parent is, nearer than a twentieth of the bone into the
    /// parent: an end marker at a leaf's own place.
    pub(super) fn at_parent(&self, j: usize) -> bool {
        let Some(p) = self.parent(j) else { return false };
        let bone = self.parent(p).map_or(0.0, |g| (self.at[p] - self.at[g]).length());
        (self.at[j] - self.at[p]).length() < 0.05 * bone
    }

    /// Where `end` is in the first frame; past a joint, at the joint (nothing says how far past).
    fn end_at(&self, end: End) -> Vec3 {
        match end {
            End::Joint(j) | End::Past(j) => self.at[j],
            End::Site(j) => self.tip(j),
        }
    }

    /// From `start`, where the arms part, up the one child named as its parent each time (Rigify's
    /// `spine.003` to `spine.006`), where that goes anywhere.
    fn spine_top(&self, start: usize) -> Option<usize> {
        let mut top = start;
        loop {
            let up: Vec<usize> = self
                .skeleton
                .children(top)
                .filter(|&c| !self.helper(c) && self.side(c).is_none() && self.names[c] == self.names[top])
                .collect();
            match up[..] {
                [c] => top = c,
                _ => break,
            }
        }
        (top != start).then_some(top)
    }

    /// A neck at or above `start` that ends the spine: older Poser and Biovision files (three.js's
    /// `pirouette.bvh`) stop at `neck`, the top of the head its End Site; or its only child is an end
    /// joint (`neck_End`), as a foot's can be its toe; or it ends with neither (the head past it).
    fn neck_end(&self, start: usize) -> Option<End> {
        (0..self.skeleton.len())
            .filter(|&j| {
                !self.helper(j)
                    && self.side(j).is_none()
                    && self.names[j].contains(&["neck"])
                    && (j == start || self.is_below(j, start))
            })
            .find_map(|j| {
                let children: Vec<usize> = self.skeleton.children(j).collect();
                match children[..] {
                    [] if self.skeleton.joints[j].end_site.is_some() && !self.stub(j) => Some(End::Site(j)),
                    [] => Some(End::Past(j)),
                    [end] if self.helper(end) && self.skeleton.children(end).next().is_none() => Some(End::Joint(end)),
                    _ => None,
                }
            })
    }

    /// The hips: at or above where the legs and the head meet, a hips joint by name if there is one.
    pub(super) fn hips(&self, thighs: [usize; 2], head: usize) -> Result<(usize, Basis), String> {
        let meet = self.common(thighs[0], thighs[1]).and_then(|m| self.common(m, head));
        let Some(meet) = meet else {
            return Err("the legs and the head share no joint above them".into());
        };
        let by_name = std::iter::once(meet).chain(self.ancestors(meet)).find(|&j| self.role(j) == Some(Role::Hips));
        Ok(match by_name {
            Some(h) => (h, Basis::Name),
            None => (meet, Basis::Hierarchy),
        })
    }

    /// The neck: the deepest joint above the head with Neck in its name (twist bones too: iClone's
    /// neck is NeckTwist01/02), else the head's parent; the neck itself where its End Site is the head.
    pub(super) fn neck(&self, head: End, hips: usize) -> Result<(usize, Basis), String> {
        let neck = match head {
            End::Joint(head) => {
                self.ancestors(head).take_while(|&a| a != hips).find(|&a| self.names[a].contains(&["neck"]))
            }
            End::Site(neck) | End::Past(neck) => Some(neck),
        };
        let head_joint = head.joint();
        match neck.or_else(|| self.parent(head_joint).filter(|&p| p != hips)) {
            Some(n) if self.names[n].contains(&["neck"]) => Ok((n, Basis::Name)),
            Some(n) => Ok((n, Basis::Hierarchy)),
            None => Err(format!("no joint between the hips `{}` and the head", self.name(hips))),
        }
    }

    /// The spine's joints between the hips and the neck, the chest where the arms leave them and the
    /// spine the one nearest half way up to it. A rig whose head sits on the joint the arms leave
    /// (the Emotional Body Motion captures' `Spine` → `Head`) has no neck: that joint is the chest.
    pub(super) fn spine(&self, hips: usize, neck: usize, uppers: [usize; 2]) -> Result<Spine, String> {
        let no_neck = !self.names[neck].contains(&["neck"]) && self.common(uppers[0], uppers[1]) == Some(neck);
        let mut chain: Vec<usize> =
            self.ancestors(neck).take_while(|&a| a != hips).filter(|&a| !self.helper(a)).collect();
        chain.reverse();
        if no_neck {
            chain.push(neck);
        }
        if chain.is_empty() {
            return Err(format!(
                "no spine joint between the hips `{}` and the neck `{}`",
                self.name(hips),
                self.name(neck)
            ));
        }
        let branch = |upper: usize| chain.iter().rposition(|&c| self.is_below(upper, c));
        let chest = match (branch(uppers[0]), branch(uppers[1])) {
            (Some(a), Some(b)) => a.max(b),
            _ => chain.len() - 1,
        };
        let middle = (self.at[hips] + self.at[chain[chest]]) * 0.5;
        let spine = (0..chest)
            .min_by(|&a, &b| (self.at[chain[a]] - middle).length().total_cmp(&(self.at[chain[b]] - middle).length()))
            .unwrap_or(chest);
        Ok(Spine { chain, spine, chest, no_neck })
    }

    /// The up axis, nearest the feet-to-head direction, and how sure it is (the share of that
    /// direction along it). Left and right are checked against the pose, forward being from the feet
    /// to the toes: limbs whose names give no side are swapped where the pose says so, and a named
    /// side the pose disputes is marked so.
    pub(super) fn orient(&self, limbs: &mut Limbs, head: End) -> (Up, f32) {
        let toe_at = |l: &Leg| self.end_at(l.toe);
        let [left, right] = &limbs.legs;
        let feet = (self.at[left.foot] + self.at[right.foot]) * 0.5;
        let rise = self.end_at(head) - feet;
        let up = Up::nearest(rise);
        let up_v = up.axis();
        let toward = (toe_at(left) - self.at[left.foot]) + (toe_at(right) - self.at[right.foot]);
        let forward = (toward - up_v * toward.dot(up_v)).normalize_or_zero();
        let left_v = up_v.cross(forward);
        let named = |j: usize| self.side(j).is_some();
        let swapped = |a: Vec3, b: Vec3| (a - b).dot(left_v) < 0.0;
        if forward != Vec3::ZERO {
            let Limbs { legs, arms, leg_bases, arm_bases } = limbs;
            let leg_wrong = swapped(self.at[legs[0].thigh], self.at[legs[1].thigh]);
            let arm_wrong = swapped(self.at[arms[0].upper], self.at[arms[1].upper]);
            if !named(legs[0].calf) && leg_wrong {
                legs.swap(0, 1);
                leg_bases.swap(0, 1);
            }
            if !named(arms[0].forearm) && arm_wrong {
                arms.swap(0, 1);
                arm_bases.swap(0, 1);
            }
            for (b, name_side, wrong) in
                [(leg_bases, named(legs[0].calf), leg_wrong), (arm_bases, named(arms[0].forearm), arm_wrong)]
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
        (up, rise.abs().max_element() / rise.length().max(1e-9))
    }

    /// The shallowest joints below `root` (or anywhere) that satisfy `pick`; an error names them when
    /// more than one shares the least depth on different branches.
    pub(super) fn shallowest(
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

    /// The first joint below `j` that is no helper, following the branch with the most joints.
    pub(super) fn next(&self, j: usize) -> Option<usize> {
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
