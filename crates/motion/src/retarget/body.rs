//! Motion on the canonical joints and the body it is put in: proportions, the pelvis, the feet
//! and the shoulders in one shape, mirroring, and the augmentations that act on a whole clip.

use glam::{Mat3, Quat, Vec3};

use super::shape::{
    ARMS, FLAT_FOOT_LIFT, Hanging, MIN_FLAT_FEET, ancestors, canonical_shoulders, chest, shoulders_in, torso,
    turn_shoulders, turn_toes,
};
use crate::canonical::{self, JOINTS, joint};
use crate::features::Quirks;
use crate::layout;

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

/// Index `i` of a sequence of `n` played forwards, backwards, forwards…: 0, 1, …, n − 1, n − 2, …, 0, 1, …
fn back_and_forth(i: usize, n: usize) -> usize {
    if n < 2 {
        return 0;
    }
    let k = i % (2 * (n - 1));
    if k < n { k } else { 2 * (n - 1) - k }
}
