//! What the viewer and the filmstrip draw: clips of world-space joint positions with their bones and,
//! where known, foot contacts.

use std::path::Path;

use glam::Vec3;
use manifold_motion::canonical;
use manifold_motion::clip::Clip;
use manifold_motion::features::{self, Placement, Quirks};
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{Motion, bvh, dataset};

use crate::error::{Error, Result};

/// One clip to show.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewClip {
    pub name: String,
    pub frame_time: f64,
    /// Parent of each joint; `None` for roots (and for the reference joint, which is drawn as a marker).
    pub parents: Vec<Option<usize>>,
    /// (frames, joints), Y up.
    pub positions: Vec<Vec3>,
    /// Per frame, the four contact flags of `feet` (left heel, left toe, right heel, right toe).
    pub contacts: Option<Vec<[bool; 4]>>,
    /// The joints the contacts belong to.
    pub feet: [usize; 4],
    /// The joint whose ground projection is the trajectory.
    pub root: usize,
}

impl ViewClip {
    pub fn joints(&self) -> usize {
        self.parents.len()
    }

    pub fn frames(&self) -> usize {
        self.positions.len() / self.joints().max(1)
    }

    pub fn frame(&self, f: usize) -> &[Vec3] {
        let j = self.joints();
        &self.positions[f * j..(f + 1) * j]
    }

    /// A clip from features (frames, CHANNELS): integrated to world space, contacts from the channels.
    pub fn from_features(name: &str, data: &[f32], frame_time: f64, placement: Placement) -> ViewClip {
        let positions = features::to_world(data, placement, false);
        let contacts = data
            .chunks_exact(CHANNELS)
            .map(|frame| {
                let c = &frame[layout::CONTACTS];
                [c[0] > 0.5, c[1] > 0.5, c[2] > 0.5, c[3] > 0.5]
            })
            .collect();
        // The reference → hips link is not a bone.
        let mut parents = canonical::PARENTS.to_vec();
        parents[canonical::joint::HIPS] = None;
        ViewClip {
            name: name.to_string(),
            frame_time,
            parents,
            positions,
            contacts: Some(contacts),
            feet: layout::CONTACT_JOINTS,
            root: canonical::joint::REFERENCE,
        }
    }

    /// A BVH motion drawn on its own skeleton, without contacts. Its units are unknown, so it is
    /// scaled to the canonical skeleton's height (about 24 units) and the name says by how much. The
    /// root is the joint whose position channels move it most (Bandai-Namco's `joint_Root` never
    /// moves; its `Hips` does), and nothing above the root is drawn.
    pub fn from_motion(name: &str, motion: &Motion) -> ViewClip {
        let joints = motion.skeleton.len();
        let frames = motion.frames();
        let travel = |j: usize| {
            let first = motion.translations.get(j).copied().unwrap_or_default();
            (0..frames).map(|f| (motion.translations[f * joints + j] - first).length()).fold(0.0f32, f32::max)
        };
        let root = (0..joints)
            .filter(|&j| motion.skeleton.joints[j].has_position())
            .max_by(|&a, &b| travel(a).total_cmp(&travel(b)))
            .unwrap_or(0);
        let mut above = vec![false; joints];
        let mut j = root;
        while let Some(p) = motion.skeleton.joints[j].parent {
            above[p] = true;
            j = p;
        }
        let parents = motion.skeleton.joints.iter().map(|j| j.parent.filter(|p| !above[*p])).collect();
        let mut positions = motion.global_positions();
        let (lo, hi) = positions.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
        let scale = if hi - lo > 1e-6 { CANONICAL_HEIGHT / (hi - lo) } else { 1.0 };
        for p in &mut positions {
            *p = (*p - Vec3::Y * lo) * scale;
        }
        ViewClip {
            name: format!("{name} (own skeleton, scaled ×{scale:.3})"),
            frame_time: motion.frame_time,
            parents,
            positions,
            contacts: None,
            feet: [root; 4],
            root,
        }
    }
}

/// Head height of the canonical skeleton standing, in canonical units.
pub const CANONICAL_HEIGHT: f32 = 24.0;

/// The clips of one input file. A BVH whose skeleton a joint map knows goes through the features (so
/// it shows contacts and the canonical skeleton, scaled to canonical units); any other BVH is drawn on
/// its own skeleton. A dataset gives one clip per window in `windows`. What a BVH file does against
/// the letter of the format that its reading accepted goes into `warnings`.
pub fn load(
    path: &Path,
    skeleton: &SkeletonChoice,
    windows: std::ops::Range<usize>,
    warnings: &mut Vec<manifold_motion::BvhWarning>,
) -> Result<Vec<ViewClip>> {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let is_bvh = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
    if is_bvh {
        let (motion, noted) = bvh::read_noting(path, bvh::Limits::default()).map_err(manifold_motion::Error::from)?;
        warnings.extend(noted);
        return Ok(vec![match Clip::from_motion(path, motion.clone(), skeleton, manifold_motion::clip::MODEL_FPS) {
            Ok(clip) => {
                let f = clip.features(Quirks::Corrected);
                ViewClip::from_features(&name, &f.data, f.frame_time, f.placement)
            }
            Err(manifold_motion::Error::Unmapped { .. }) => ViewClip::from_motion(&name, &motion),
            Err(e) => return Err(e.into()),
        }]);
    }
    let data = dataset::read(path)?;
    let end = windows.end.min(data.len());
    if windows.start >= end {
        return Err(Error::Input {
            path: path.into(),
            problem: format!("has {} windows; --windows {}..{} selects none", data.len(), windows.start, windows.end),
        });
    }
    let frame_time = 1.0 / data.frame_rate;
    Ok((windows.start..end)
        .map(|n| {
            let w = data.window;
            // Windows are (channels, frames); features are (frames, channels).
            let window = data.window(n);
            let frames: Vec<f32> = (0..w).flat_map(|t| (0..CHANNELS).map(move |c| window[c * w + t])).collect();
            let source = data.files.get(data.window_file[n] as usize).map_or("?", |f| f.path.as_str());
            let source = Path::new(source).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            ViewClip::from_features(&format!("{name}#{n} ({source})"), &frames, frame_time, Placement::default())
        })
        .collect())
}
