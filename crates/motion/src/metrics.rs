//! How far a motion is from another, in the measures of Kaufmann et al. 2020 and the spec's
//! calibration: mean joint position error in the root-local frame and in world space, foot skating
//! on contact frames, and bone-length error. Inputs are features (frames, CHANNELS); results are in
//! canonical units (multiply by cm per unit).

use glam::Vec3;

use crate::canonical::{self, JOINTS};
use crate::features::{self, Placement};
use crate::layout::{self, CHANNELS};

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    /// Mean joint distance in the root-local frame, the reference joint excluded.
    pub mpjpe: f64,
    /// The same after each motion is integrated along its own root velocities.
    pub mpjpe_world: f64,
    /// Mean horizontal movement per frame of feet on the reference's contact frames.
    pub foot_skate: f64,
    /// Mean |bone length − the reference's mean length of that bone|.
    pub bone_length: f64,
    /// Mean distance per frame between the two root velocities (x, z, in the root's frame): with
    /// `yaw_velocity`, what the world error is integrated from.
    pub root_velocity: f64,
    /// Mean |ω − the reference's ω|, radians per frame.
    pub yaw_velocity: f64,
    /// The steady part of the root velocity error: the mean over frames of the test's velocity
    /// less the reference's, (x, z) in the root's frame, sideways and forward. A model that walks
    /// a clip that stands shows here; unlike the error that comes and goes, it grows the world
    /// error with every frame.
    pub root_drift: [f64; 2],
    /// The steady part of the turning error: the mean of ω − the reference's ω, radians per frame.
    pub yaw_drift: f64,
}

impl Errors {
    /// `|root_drift|`, per frame.
    pub fn root_drift_length(&self) -> f64 {
        self.root_drift[0].hypot(self.root_drift[1])
    }
}

fn joints_local(frame: &[f32]) -> impl Iterator<Item = Vec3> + '_ {
    (1..JOINTS).map(move |j| {
        let c = &frame[layout::joint(j)];
        Vec3::new(c[0], c[1], c[2])
    })
}

/// The errors of `test` against `reference`, over the frames both have.
pub fn errors(reference: &[f32], test: &[f32]) -> Errors {
    errors_by_bone(reference, test).0
}

/// [`errors`], and per bone ([`BONES`], each named by the joint it ends) the mean over the frames
/// of |its length in `test` − its mean length in `reference`|, whose mean is
/// [`Errors::bone_length`].
pub fn errors_by_bone(reference: &[f32], test: &[f32]) -> (Errors, Vec<f64>) {
    let frames = (reference.len() / CHANNELS).min(test.len() / CHANNELS);
    if frames == 0 {
        return (Errors::default(), vec![0.0; BONES.len()]);
    }
    let frame = |d: &[f32], t: usize| d[t * CHANNELS..(t + 1) * CHANNELS].to_vec();
    let (mut local, mut count) = (0.0f64, 0usize);
    for t in 0..frames {
        let (a, b) = (frame(reference, t), frame(test, t));
        for (p, q) in joints_local(&a).zip(joints_local(&b)) {
            local += f64::from((p - q).length());
            count += 1;
        }
    }
    let world_ref = features::to_world(&reference[..frames * CHANNELS], Placement::default(), false);
    let world_test = features::to_world(&test[..frames * CHANNELS], Placement::default(), false);
    let mut world = 0.0f64;
    for t in 0..frames {
        for j in 1..JOINTS {
            world += f64::from((world_ref[t * JOINTS + j] - world_test[t * JOINTS + j]).length());
        }
    }
    let skate = skating(reference, &world_test, frames);
    let bones = bone_errors_of(&world_ref, &world_test, frames);
    let (mut velocity, mut yaw) = (0.0f64, 0.0f64);
    let (mut drift, mut turn) = ([0.0f64; 2], 0.0f64);
    for t in 0..frames {
        let (a, b) = (&reference[t * CHANNELS..(t + 1) * CHANNELS], &test[t * CHANNELS..(t + 1) * CHANNELS]);
        let (va, vb) = (&a[layout::ROOT_VELOCITY], &b[layout::ROOT_VELOCITY]);
        velocity += f64::from((va[0] - vb[0]).hypot(va[1] - vb[1]));
        drift[0] += f64::from(vb[0] - va[0]);
        drift[1] += f64::from(vb[1] - va[1]);
        let w = b[layout::ROOT_YAW] - a[layout::ROOT_YAW];
        yaw += f64::from(w.abs());
        turn += f64::from(w);
    }
    let errors = Errors {
        mpjpe: local / count.max(1) as f64,
        mpjpe_world: world / (frames * (JOINTS - 1)) as f64,
        foot_skate: skate,
        bone_length: bones.iter().sum::<f64>() / bones.len() as f64,
        root_velocity: velocity / frames as f64,
        yaw_velocity: yaw / frames as f64,
        root_drift: drift.map(|d| d / frames as f64),
        yaw_drift: turn / frames as f64,
    };
    (errors, bones)
}

/// The canonical joints that end a bone: every one but the reference joint and the hips.
pub const BONES: std::ops::Range<usize> = 2..JOINTS;

fn bone_errors_of(world_ref: &[Vec3], world_test: &[Vec3], frames: usize) -> Vec<f64> {
    let bone = |w: &[Vec3], t: usize, j: usize| {
        let p = canonical::PARENTS[j].unwrap_or(0);
        (w[t * JOINTS + j] - w[t * JOINTS + p]).length()
    };
    BONES
        .map(|j| {
            let rest = (0..frames).map(|t| bone(world_ref, t, j)).sum::<f32>() / frames as f32;
            (0..frames).map(|t| f64::from((bone(world_test, t, j) - rest).abs())).sum::<f64>() / frames as f64
        })
        .collect()
}

/// Each joint's root-local displacement from `reference` to `test`, frame by frame: (frames,
/// JOINTS − 1), the reference joint left out, in canonical units.
pub fn joint_displacements(reference: &[f32], test: &[f32]) -> Vec<Vec3> {
    let frames = (reference.len() / CHANNELS).min(test.len() / CHANNELS);
    let mut out = Vec::with_capacity(frames * (JOINTS - 1));
    for t in 0..frames {
        let rows = t * CHANNELS..(t + 1) * CHANNELS;
        let (a, b) = (&reference[rows.clone()], &test[rows]);
        out.extend(joints_local(b).zip(joints_local(a)).map(|(q, p)| q - p));
    }
    out
}

/// The error joint by joint, split into a fixed offset and the rest.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointErrors {
    /// Per joint (the reference joint left out), the mean distance.
    pub mpjpe: Vec<f64>,
    /// Per joint, the mean displacement: the part of its error that is the same in every frame,
    /// as when a rig puts its hip joints lower than the rigs a model was trained on.
    pub offset: Vec<Vec3>,
    /// Per joint, the mean distance once its offset is taken away: the part that moves.
    pub less_offset: Vec<f64>,
}

impl JointErrors {
    /// Mean per-joint displacement lengths, `offset`'s norm averaged over the joints.
    pub fn mean_offset(&self) -> f64 {
        self.offset.iter().map(|o| f64::from(o.length())).sum::<f64>() / self.offset.len().max(1) as f64
    }

    /// The root-local error over all joints once each joint's offset is taken away.
    pub fn mean_less_offset(&self) -> f64 {
        self.less_offset.iter().sum::<f64>() / self.less_offset.len().max(1) as f64
    }

    /// The root-local error over all joints.
    pub fn mean(&self) -> f64 {
        self.mpjpe.iter().sum::<f64>() / self.mpjpe.len().max(1) as f64
    }
}

/// [`JointErrors`] of displacements gathered from [`joint_displacements`] (of one clip or of many,
/// each in its own units already scaled to a common one).
pub fn joint_errors(displacements: &[Vec3]) -> JointErrors {
    let n = JOINTS - 1;
    let frames = displacements.len() / n;
    if frames == 0 {
        return JointErrors::default();
    }
    let per_joint = |j: usize| displacements.iter().skip(j).step_by(n).take(frames);
    let offset: Vec<Vec3> = (0..n)
        .map(|j| {
            let sum = per_joint(j).fold(glam::DVec3::ZERO, |s, d| s + d.as_dvec3());
            (sum / frames as f64).as_vec3()
        })
        .collect();
    let mean = |f: &dyn Fn(Vec3) -> f32, j: usize| per_joint(j).map(|&d| f64::from(f(d))).sum::<f64>() / frames as f64;
    JointErrors {
        mpjpe: (0..n).map(|j| mean(&|d| d.length(), j)).collect(),
        less_offset: (0..n).map(|j| mean(&|d| (d - offset[j]).length(), j)).collect(),
        offset,
    }
}

/// Mean horizontal movement per frame of `test`'s feet on `reference`'s contact frames.
pub fn foot_skate(reference: &[f32], test: &[f32]) -> f64 {
    let frames = (reference.len() / CHANNELS).min(test.len() / CHANNELS);
    let world = features::to_world(&test[..frames * CHANNELS], Placement::default(), false);
    skating(reference, &world, frames)
}

fn skating(reference: &[f32], world_test: &[Vec3], frames: usize) -> f64 {
    let (mut skate, mut contacts) = (0.0f64, 0usize);
    for t in 0..frames.saturating_sub(1) {
        let on = &reference[t * CHANNELS + layout::CONTACTS.start..t * CHANNELS + layout::CONTACTS.end];
        for (k, &joint) in layout::CONTACT_JOINTS.iter().enumerate() {
            if on[k] > 0.5 {
                let d = world_test[(t + 1) * JOINTS + joint] - world_test[t * JOINTS + joint];
                skate += f64::from(Vec3::new(d.x, 0.0, d.z).length());
                contacts += 1;
            }
        }
    }
    skate / contacts.max(1) as f64
}

/// The skating ratio of Guided Motion Diffusion's `calculate_skating_ratio`, the published measure:
/// the toes down-sampled to 20 fps; a foot is in contact when its height is under 5 cm on two
/// consecutive frames, and skates when in contact with a horizontal speed over 0.5 m/s whose 5-frame
/// mean (zeros past the ends) is also over 0.5 m/s; the ratio is the share of frame pairs in which
/// either foot skates. `world` is `(frames, JOINTS)` at `fps` with y above the floor, in canonical
/// units of `cm_per_unit`.
pub fn skating_ratio(world: &[Vec3], fps: f64, cm_per_unit: f64) -> f64 {
    let step = (fps / 20.0).round().max(1.0) as usize;
    let frames = world.len() / JOINTS;
    let samples: Vec<usize> = (0..frames).step_by(step).collect();
    if samples.len() < 2 {
        return 0.0;
    }
    let metres = cm_per_unit / 100.0;
    let pairs = samples.len() - 1;
    let mut skating = vec![false; pairs];
    for toe in [canonical::joint::LEFT_TOE, canonical::joint::RIGHT_TOE] {
        let at = |k: usize| world[samples[k] * JOINTS + toe];
        let speed: Vec<f64> = (0..pairs)
            .map(|k| {
                let d = at(k + 1) - at(k);
                f64::from(Vec3::new(d.x, 0.0, d.z).length()) * metres * 20.0
            })
            .collect();
        for k in 0..pairs {
            let window: f64 = (k.saturating_sub(2)..(k + 3).min(pairs)).map(|i| speed[i]).sum::<f64>() / 5.0;
            let low = |i: usize| f64::from(at(i).y) * metres < 0.05;
            if low(k) && low(k + 1) && speed[k] > 0.5 && window > 0.5 {
                skating[k] = true;
            }
        }
    }
    skating.iter().filter(|&&s| s).count() as f64 / pairs as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 60 fps toes moving on the ground at `speed` m/s, `height` cm up, in units of 1 cm.
    fn toes(frames: usize, speed: f32, height: f32) -> Vec<Vec3> {
        let mut world = vec![Vec3::ZERO; frames * JOINTS];
        for t in 0..frames {
            for toe in [canonical::joint::LEFT_TOE, canonical::joint::RIGHT_TOE] {
                world[t * JOINTS + toe] = Vec3::new(0.0, height, speed * 100.0 * t as f32 / 60.0);
            }
        }
        world
    }

    #[test]
    fn a_fixed_offset_is_told_from_the_error_that_moves() {
        use crate::layout;
        let frames = 50;
        let reference: Vec<f32> = (0..frames * CHANNELS).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut test = reference.clone();
        let (hip, foot) = (canonical::joint::LEFT_UP_LEG, canonical::joint::LEFT_FOOT);
        for t in 0..frames {
            let row = &mut test[t * CHANNELS..(t + 1) * CHANNELS];
            // The left hip joint 3 units lower in every frame; the left foot ±1 along x by turns.
            row[layout::joint(hip)][1] -= 3.0;
            row[layout::joint(foot)][0] += if t % 2 == 0 { 1.0 } else { -1.0 };
        }
        let e = joint_errors(&joint_displacements(&reference, &test));
        let (h, f) = (hip - 1, foot - 1);
        assert!((e.offset[h] - Vec3::new(0.0, -3.0, 0.0)).length() < 1e-5, "{:?}", e.offset[h]);
        assert!((e.mpjpe[h] - 3.0).abs() < 1e-5 && e.less_offset[h] < 1e-5);
        assert!(
            e.offset[f].length() < 1e-5 && (e.mpjpe[f] - 1.0).abs() < 1e-5 && (e.less_offset[f] - 1.0).abs() < 1e-5
        );
        // Over the 21 joints: the hip's 3 units and the foot's 1, the offset the hip's alone.
        assert!((e.mean() - 4.0 / 21.0).abs() < 1e-6 && (e.mean_offset() - 3.0 / 21.0).abs() < 1e-6);
        assert!((e.mean_less_offset() - 1.0 / 21.0).abs() < 1e-6);
        assert!((errors(&reference, &test).mpjpe - e.mean()).abs() < 1e-6, "the same root-local error");
    }

    #[test]
    fn the_skating_ratio_counts_low_fast_toes_only() {
        // Sliding along the floor: at 1 m/s every one of the 199 pairs at 20 fps skates; at 0.7 m/s
        // all but the first and the last, whose 5-frame means the zeros past the ends pull under 0.5 m/s.
        assert_eq!(skating_ratio(&toes(600, 1.0, 1.0), 60.0, 1.0), 1.0);
        let slower = skating_ratio(&toes(600, 0.7, 1.0), 60.0, 1.0);
        assert!((slower - 197.0 / 199.0).abs() < 1e-9, "{slower}");
        // Planted, lifted above 5 cm, or too slow: none.
        assert_eq!(skating_ratio(&toes(600, 0.0, 1.0), 60.0, 1.0), 0.0);
        assert_eq!(skating_ratio(&toes(600, 1.0, 6.0), 60.0, 1.0), 0.0);
        assert_eq!(skating_ratio(&toes(600, 0.4, 1.0), 60.0, 1.0), 0.0);
        // Units: the same toes at 2 cm per unit are twice as fast.
        assert!(skating_ratio(&toes(600, 0.4, 1.0), 60.0, 2.0) > 0.9);
    }
}
