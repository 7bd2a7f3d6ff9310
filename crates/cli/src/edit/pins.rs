//! Pins from a constraints file, checked against the clip and put into feature channels, and how
//! far an edit leaves each from its target.

use std::path::Path;

use anyhow::bail;
use glam::{Quat, Vec3};
use manifold_core::ops::pin::{Pin, Space};
use manifold_motion::canonical;
use manifold_motion::clip::{Clip, MODEL_FPS};
use manifold_motion::constraints::PinSpec;
use manifold_motion::features::{self, Features, Placement};
use manifold_motion::layout::{self, CHANNELS};

/// A pin as the input file states it, resolved onto the features.
pub(super) struct Resolved {
    pub(super) spec: PinSpec,
    pub(super) joint: usize,
    pub(super) pin: Pin,
}

/// Checks each pin against the clip and turns it into feature channels, frames and units.
pub(super) fn resolve(specs: &[PinSpec], clip: &Clip, f: &Features, path: &Path) -> anyhow::Result<Vec<Resolved>> {
    let skeleton = &clip.source.skeleton;
    let mapped: Vec<(usize, &str)> = (1..canonical::JOINTS)
        .filter_map(|j| clip.binding.indices[j].map(|i| (j, skeleton.joints[i].name.as_str())))
        .collect();
    let source_frames = clip.source.translations.len() / skeleton.len().max(1);
    let ratio = MODEL_FPS * clip.source.frame_time;
    let last = f.frames() - 1;
    let scale = clip.binding.scale;
    let mut out = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let what = format!("{}: pin {} (joint `{}`)", path.display(), k + 1, spec.joint);
        let Some(&(joint, _)) = mapped.iter().find(|(_, name)| *name == spec.joint) else {
            let names: Vec<&str> = mapped.iter().map(|(_, n)| *n).collect();
            let known = skeleton.joints.iter().any(|j| j.name == spec.joint);
            let why = if known {
                "is in the file but not one of the joints the manifold models"
            } else {
                "is not a joint of the input"
            };
            bail!("{what} {why}; the joints that can be pinned are {}", names.join(", "));
        };
        let [a, b] = spec.frames;
        if a > b || b >= source_frames {
            bail!("{what}: frames [{a}, {b}] are outside the input's 0..={}", source_frames.saturating_sub(1));
        }
        if !(spec.position.iter().all(|v| v.is_finite()) && spec.weight.is_finite() && spec.weight >= 0.0) {
            bail!("{what}: the position must be finite and the weight a number ≥ 0");
        }
        let frame = |s: usize| ((s as f64 * ratio).round() as usize).min(last);
        let p = Vec3::new(spec.position[0] as f32, spec.position[1] as f32, spec.position[2] as f32) * scale;
        let (space, target) = match spec.space.as_str() {
            "world" => {
                let placement = f.placement;
                let flat = Quat::from_rotation_y(-placement.heading) * (Vec3::new(p.x, 0.0, p.z) - placement.origin);
                (Space::World, [flat.x, p.y - placement.floor, flat.z])
            }
            "root" => (Space::Local { relative: Some(layout::joint(canonical::joint::HIPS).start) }, p.to_array()),
            other => bail!("{what}: space `{other}`; use \"world\" or \"root\""),
        };
        let channel = layout::joint(joint).start;
        let pin = Pin { channel, space, first: frame(a), last: frame(b), target, weight: spec.weight as f32 };
        out.push(Resolved { spec: spec.clone(), joint, pin });
    }
    Ok(out)
}

/// Each pin's mean and largest distance from its target, in the input file's units.
pub(super) fn pin_distances(pins: &[Resolved], data: &[f32], scale: f32) -> Vec<(f64, f64)> {
    let world = features::to_world(data, Placement::default(), false);
    pins.iter()
        .map(|r| {
            let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
            for t in r.pin.first..=r.pin.last {
                let q = match r.pin.space {
                    Space::World => world[t * canonical::JOINTS + r.joint],
                    Space::Local { .. } => {
                        let at = |j: usize| Vec3::from_slice(&data[t * CHANNELS + layout::joint(j).start..][..3]);
                        at(r.joint) - at(canonical::joint::HIPS)
                    }
                };
                let d = f64::from((q - Vec3::from(r.pin.target)).length() / scale);
                sum += d;
                max = max.max(d);
                n += 1;
            }
            (sum / n.max(1) as f64, max)
        })
        .collect()
}
