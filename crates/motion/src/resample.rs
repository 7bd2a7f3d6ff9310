//! Changing a motion's frame rate: slerp for rotations, lerp for translations.

use glam::Vec3;

use crate::skeleton::Motion;

/// `motion` at `fps` frames per second. When the rate ratio is within 0.1 % of a whole number (CMU's
/// 120.0048 fps to 60), frames are taken at that exact stride, as the original's `anim[::2]` does; when
/// its inverse is (30 to 60), every source frame is kept and whole-factor in-betweens are added. Either
/// way the frame time follows the source's clock.
pub fn resample(motion: &Motion, fps: f64) -> Motion {
    let ratio = motion.fps() / fps;
    let joints = motion.skeleton.len();
    let frames = motion.frames();
    if (ratio - ratio.round()).abs() < 1e-3 && ratio.round() >= 1.0 {
        let stride = ratio.round() as usize;
        let keep: Vec<usize> = (0..frames).step_by(stride).collect();
        return Motion {
            skeleton: motion.skeleton.clone(),
            frame_time: motion.frame_time * stride as f64,
            translations: keep.iter().flat_map(|&f| motion.local_translations(f).iter().copied()).collect(),
            rotations: keep.iter().flat_map(|&f| motion.local_rotations(f).iter().copied()).collect(),
        };
    }
    // Upsampling by a whole factor (Bandai-Namco's 30.00003 fps to 60) keeps every source frame.
    let (ratio, frame_time) = if (1.0 / ratio - (1.0 / ratio).round()).abs() < 1e-3 {
        let factor = (1.0 / ratio).round();
        (1.0 / factor, motion.frame_time / factor)
    } else {
        (ratio, 1.0 / fps)
    };
    let count = ((frames - 1) as f64 / ratio + 1e-6).floor() as usize + 1;
    let mut translations = Vec::with_capacity(count * joints);
    let mut rotations = Vec::with_capacity(count * joints);
    for k in 0..count {
        let s = k as f64 * ratio;
        let i = (s.floor() as usize).min(frames - 1);
        let next = (i + 1).min(frames - 1);
        let a = (s - i as f64).clamp(0.0, 1.0) as f32;
        let (t0, t1) = (motion.local_translations(i), motion.local_translations(next));
        let (r0, r1) = (motion.local_rotations(i), motion.local_rotations(next));
        translations.extend(t0.iter().zip(t1).map(|(p, q)| Vec3::lerp(*p, *q, a)));
        rotations.extend(r0.iter().zip(r1).map(|(p, q)| p.slerp(*q, a).normalize()));
    }
    Motion { skeleton: motion.skeleton.clone(), frame_time, translations, rotations }
}
