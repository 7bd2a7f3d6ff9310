//! Procedural locomotion on the canonical skeleton, with known answers: a walk cycle at a chosen speed
//! and turn rate, feet planted on the ground and reached by analytic two-bone leg IK.
//!
//! It is test data whose contacts, root velocity and yaw velocity are known exactly, and the embedded
//! default data of `train` when no dataset is given. Every bone keeps its canonical length.

use std::f32::consts::TAU;

use glam::{Quat, Vec3};

use crate::canonical::{JOINTS, OFFSETS, bone_length, joint};
use crate::retarget::CanonicalMotion;

/// A walk: the root moves at `speed` units per second along a path turning at `turn_rate` radians per
/// second (positive turns left, towards +X when facing +Z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gait {
    pub speed: f32,
    pub turn_rate: f32,
    /// Seconds per gait cycle (two steps).
    pub period: f32,
    /// Fraction of the cycle each foot is planted.
    pub duty: f32,
    pub seconds: f32,
    pub fps: f64,
}

impl Gait {
    pub fn walk(speed: f32, turn_rate: f32) -> Gait {
        Gait { speed, turn_rate, period: 1.0, duty: 0.6, seconds: 8.0, fps: crate::clip::MODEL_FPS }
    }

    /// The fastest speed at which the planted foot stays within reach of the hip.
    pub fn max_speed(&self) -> f32 {
        let vertical = HIP_HEIGHT - BOB - 1.79463 - ANKLE_HEIGHT;
        let leg = 0.995
            * (bone_length(joint::LEFT_LEG) + bone_length(joint::LEFT_FOOT))
                .min(bone_length(joint::RIGHT_LEG) + bone_length(joint::RIGHT_FOOT));
        let reach = (leg * leg - vertical * vertical).sqrt();
        2.0 * reach / (self.period * self.duty)
    }
}

/// A generated clip and what its features must show.
#[derive(Clone, Debug)]
pub struct Synthetic {
    pub motion: CanonicalMotion,
    /// Per frame: left heel, left toe, right heel, right toe planted.
    pub contacts: Vec<[bool; 4]>,
}

const HIP_HEIGHT: f32 = 15.6;
const BOB: f32 = 0.15;
const ANKLE_HEIGHT: f32 = 0.45;
const LIFT: f32 = 1.2;

/// The root's ground position and heading at time `t`.
fn path(g: &Gait, t: f32) -> (Vec3, f32) {
    let heading = g.turn_rate * t;
    let position = if g.turn_rate.abs() < 1e-6 {
        Vec3::new(0.0, 0.0, g.speed * t)
    } else {
        let r = g.speed / g.turn_rate;
        Vec3::new(r * (1.0 - heading.cos()), 0.0, r * heading.sin())
    };
    (position, heading)
}

/// A walk on the canonical skeleton. Speeds above [`Gait::max_speed`] are clamped to it.
pub fn walk(gait: Gait) -> Synthetic {
    let g = Gait { speed: gait.speed.clamp(0.0, gait.max_speed()), ..gait };
    let frames = (f64::from(g.seconds) * g.fps).round() as usize + 1;
    let mut positions = Vec::with_capacity(frames * JOINTS);
    let mut contacts = Vec::with_capacity(frames);
    let offset = |j: usize| Vec3::from(OFFSETS[j]);
    for f in 0..frames {
        let t = (f as f64 / g.fps) as f32;
        let (ground, heading) = path(&g, t);
        let yaw = Quat::from_rotation_y(heading);
        let mut p = [Vec3::ZERO; JOINTS];
        let phase = t / g.period;
        p[joint::HIPS] = ground + Vec3::Y * (HIP_HEIGHT + BOB * (2.0 * TAU * phase).cos());

        let mut planted = [false; 4];
        for (side, (up, knee, ankle, toe)) in [
            (0, (joint::LEFT_UP_LEG, joint::LEFT_LEG, joint::LEFT_FOOT, joint::LEFT_TOE)),
            (1, (joint::RIGHT_UP_LEG, joint::RIGHT_LEG, joint::RIGHT_FOOT, joint::RIGHT_TOE)),
        ] {
            p[up] = p[joint::HIPS] + yaw * offset(up);
            let (foot, foot_yaw, down) = foot_at(&g, t, side as f32 * 0.5, offset(up));
            p[ankle] = foot;
            p[knee] = knee_position(p[up], foot, bone_length(knee), bone_length(ankle), yaw * Vec3::Z);
            p[toe] = foot + Quat::from_rotation_y(foot_yaw) * offset(toe);
            planted[2 * side] = down;
            planted[2 * side + 1] = down;
        }

        // The upper body rides the hips upright; the arms hang and swing against the legs.
        for j in [joint::SPINE, joint::SPINE + 1, joint::NECK, joint::NECK + 1, joint::LEFT_ARM, joint::RIGHT_ARM] {
            let parent = crate::canonical::PARENTS[j].unwrap_or(joint::HIPS);
            p[j] = p[parent] + yaw * offset(j);
        }
        for (sign, (arm, fore, hand, index)) in [
            (1.0, (joint::LEFT_ARM, joint::LEFT_FORE_ARM, joint::LEFT_HAND, joint::LEFT_HAND_INDEX)),
            (-1.0, (joint::RIGHT_ARM, joint::RIGHT_FORE_ARM, joint::RIGHT_HAND, joint::RIGHT_HAND_INDEX)),
        ] {
            let swing = sign * 0.35 * (TAU * phase).sin() * (g.speed / g.max_speed().max(1e-6)).min(1.0);
            let upper = yaw * Quat::from_rotation_x(-swing) * Vec3::NEG_Y;
            let lower = yaw * Quat::from_rotation_x(-swing - 0.25) * Vec3::NEG_Y;
            p[fore] = p[arm] + upper * bone_length(fore);
            p[hand] = p[fore] + lower * bone_length(hand);
            p[index] = p[hand] + lower * bone_length(index);
        }
        positions.extend_from_slice(&p);
        contacts.push(planted);
    }
    Synthetic { motion: CanonicalMotion::new(positions, 1.0 / g.fps), contacts }
}

/// The ankle position and foot heading of one foot at time `t`, and whether it is planted. Foot
/// `shift` is its phase offset in cycles; it plants under its hip at mid-stance.
fn foot_at(g: &Gait, t: f32, shift: f32, hip: Vec3) -> (Vec3, f32, bool) {
    let cycle = t / g.period - shift;
    let k = cycle.floor();
    let s = cycle - k;
    let plant = |k: f32| {
        let mid = ((k + g.duty * 0.5) + shift) * g.period;
        let (ground, heading) = path(g, mid);
        let lateral = Quat::from_rotation_y(heading) * Vec3::new(hip.x, 0.0, 0.0);
        (ground + lateral + Vec3::Y * ANKLE_HEIGHT, heading)
    };
    if s < g.duty {
        let (at, heading) = plant(k);
        (at, heading, true)
    } else {
        let ((from, h0), (to, h1)) = (plant(k), plant(k + 1.0));
        let u = (s - g.duty) / (1.0 - g.duty);
        let ease = u * u * (3.0 - 2.0 * u);
        let lift = Vec3::Y * LIFT * (std::f32::consts::PI * u).sin();
        (from.lerp(to, ease) + lift, h0 + (h1 - h0) * ease, false)
    }
}

/// Two-bone IK: the knee that keeps both bone lengths, bending towards `forward`.
fn knee_position(hip: Vec3, ankle: Vec3, thigh: f32, shin: f32, forward: Vec3) -> Vec3 {
    let to = ankle - hip;
    let d = to.length().clamp(1e-4, thigh + shin - 1e-4);
    let u = to / to.length().max(1e-6);
    let along = (thigh * thigh - shin * shin + d * d) / (2.0 * d);
    let out = (thigh * thigh - along * along).max(0.0).sqrt();
    let bend = (forward - u * forward.dot(u)).normalize_or(Vec3::Z);
    hip + u * along + bend * out
}

/// The embedded locomotion set: walks at five speeds and five turn rates, 8 s each.
pub fn locomotion_set() -> Vec<(String, Synthetic)> {
    let mut out = Vec::new();
    for speed in [0.0f32, 4.0, 8.0, 11.0, 14.0] {
        for turn in [-0.5f32, -0.25, 0.0, 0.25, 0.5] {
            let name = format!("synthetic/walk_speed{speed}_turn{turn}");
            out.push((name, walk(Gait::walk(speed, turn))));
        }
    }
    out
}
