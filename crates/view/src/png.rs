//! PNG filmstrips: `columns` evenly spaced frames of every clip, one row per clip, drawn with the
//! pure-Rust rasteriser tiny-skia so previews work without a display.
//!
//! Each cell looks at its frame from the same three-quarter orthographic camera, centred on the
//! clip's root at that frame: bones in the clip's colour, the root trajectory on a ground grid, and
//! feet in contact ringed in white.

use glam::{Quat, Vec3};
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::error::{Error, Result};
use crate::scene::ViewClip;

/// Clip colours, in order; the HTML viewer uses the same.
pub const PALETTE: [[u8; 3]; 6] =
    [[240, 140, 40], [60, 150, 240], [80, 200, 120], [220, 80, 200], [230, 210, 60], [70, 210, 220]];
pub const BACKGROUND: [u8; 3] = [30, 31, 36];
pub const GRID: [u8; 3] = [70, 72, 80];

#[derive(Clone, Copy, Debug)]
pub struct Filmstrip {
    pub columns: usize,
    pub cell_width: u32,
    pub cell_height: u32,
}

impl Default for Filmstrip {
    fn default() -> Self {
        Filmstrip { columns: 8, cell_width: 200, cell_height: 260 }
    }
}

/// The camera of one cell: where a world point lands in the image.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    centre: Vec3,
    turn: Quat,
    scale: f32,
    origin: (f32, f32),
}

impl Camera {
    pub fn project(&self, p: Vec3) -> (f32, f32) {
        let q = self.turn * (p - self.centre);
        (self.origin.0 + self.scale * q.x, self.origin.1 - self.scale * q.y)
    }
}

/// The frames a filmstrip shows: `columns` evenly spaced from the first to the last.
pub fn frames_shown(clip: &ViewClip, columns: usize) -> Vec<usize> {
    let last = clip.frames().saturating_sub(1);
    (0..columns).map(|c| if columns > 1 { c * last / (columns - 1) } else { 0 }).collect()
}

/// Height of the tallest pose over all clips, which sets one scale for every cell.
fn extent(clips: &[ViewClip]) -> f32 {
    let mut tallest = 1.0f32;
    for clip in clips {
        for f in 0..clip.frames() {
            let ys = clip.frame(f).iter().map(|p| p.y);
            let (lo, hi) = ys.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
            tallest = tallest.max(hi - lo.min(0.0));
        }
    }
    tallest
}

/// The camera for clip `row`'s frame `frame` in column `column`.
pub fn camera(clips: &[ViewClip], strip: Filmstrip, row: usize, column: usize, frame: usize) -> Camera {
    let clip = &clips[row];
    let root = clip.frame(frame)[clip.root];
    let height = extent(clips);
    let turn = Quat::from_rotation_x(0.35) * Quat::from_rotation_y(-0.6);
    let (w, h) = (strip.cell_width as f32, strip.cell_height as f32);
    Camera {
        centre: Vec3::new(root.x, 0.45 * height, root.z),
        turn,
        scale: 0.8 * h / height,
        origin: (column as f32 * w + 0.5 * w, row as f32 * h + 0.5 * h),
    }
}

fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    paint.anti_alias = true;
    paint
}

fn line(pixmap: &mut Pixmap, a: (f32, f32), b: (f32, f32), rgb: [u8; 3], alpha: u8, width: f32) {
    let mut pb = PathBuilder::new();
    pb.move_to(a.0, a.1);
    pb.line_to(b.0, b.1);
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width, ..Stroke::default() };
        pixmap.stroke_path(&path, &paint(rgb, alpha), &stroke, Transform::identity(), None);
    }
}

fn dot(pixmap: &mut Pixmap, at: (f32, f32), radius: f32, rgb: [u8; 3]) {
    if let Some(path) = PathBuilder::from_circle(at.0, at.1, radius) {
        pixmap.fill_path(&path, &paint(rgb, 255), FillRule::Winding, Transform::identity(), None);
    }
}

/// The filmstrip of `clips`.
pub fn render(clips: &[ViewClip], strip: Filmstrip) -> Result<Pixmap> {
    let width = strip.cell_width * strip.columns.max(1) as u32;
    let height = strip.cell_height * clips.len().max(1) as u32;
    let mut pixmap = Pixmap::new(width, height).ok_or_else(|| Error::Render(format!("a {width}×{height} image")))?;
    let [r, g, b] = BACKGROUND;
    pixmap.fill(Color::from_rgba8(r, g, b, 255));
    for (row, clip) in clips.iter().enumerate() {
        if clip.frames() == 0 {
            continue;
        }
        let colour = PALETTE[row % PALETTE.len()];
        for (column, frame) in frames_shown(clip, strip.columns).into_iter().enumerate() {
            let cam = camera(clips, strip, row, column, frame);
            let root = clip.frame(frame)[clip.root];
            ground(&mut pixmap, &cam, root);
            track(&mut pixmap, &cam, clip, root, colour);
            pose(&mut pixmap, &cam, clip, frame, colour);
        }
    }
    Ok(pixmap)
}

/// The ground grid, 4 units apart, around `root`.
fn ground(pixmap: &mut Pixmap, cam: &Camera, root: Vec3) {
    let (gx, gz) = ((root.x / 4.0).round() * 4.0, (root.z / 4.0).round() * 4.0);
    for k in -4..=4 {
        let k = k as f32 * 4.0;
        let (a, b) = (Vec3::new(gx + k, 0.0, gz - 16.0), Vec3::new(gx + k, 0.0, gz + 16.0));
        line(pixmap, cam.project(a), cam.project(b), GRID, 255, 1.0);
        let (a, b) = (Vec3::new(gx - 16.0, 0.0, gz + k), Vec3::new(gx + 16.0, 0.0, gz + k));
        line(pixmap, cam.project(a), cam.project(b), GRID, 255, 1.0);
    }
}

/// The clip's trajectory on the ground, as far as the grid around `root` reaches.
fn track(pixmap: &mut Pixmap, cam: &Camera, clip: &ViewClip, root: Vec3, colour: [u8; 3]) {
    let near = |p: &Vec3| (p.x - root.x).abs() < 15.0 && (p.z - root.z).abs() < 15.0;
    let track: Vec<Vec3> = (0..clip.frames()).map(|f| clip.frame(f)[clip.root]).collect();
    for w in track.windows(2) {
        if near(&w[0]) && near(&w[1]) {
            let (a, b) = (Vec3::new(w[0].x, 0.0, w[0].z), Vec3::new(w[1].x, 0.0, w[1].z));
            line(pixmap, cam.project(a), cam.project(b), colour, 110, 1.5);
        }
    }
}

/// The skeleton at `frame`: its bones, a dot on each bone end, and a ringed dot on each foot in
/// contact.
fn pose(pixmap: &mut Pixmap, cam: &Camera, clip: &ViewClip, frame: usize, colour: [u8; 3]) {
    let joints: Vec<(f32, f32)> = clip.frame(frame).iter().map(|&p| cam.project(p)).collect();
    for (j, parent) in clip.parents.iter().enumerate() {
        if let Some(p) = parent {
            line(pixmap, joints[*p], joints[j], colour, 255, 3.0);
        }
    }
    // Dots on bone ends only: the reference joint and joints above the root are not bones.
    for (j, &at) in joints.iter().enumerate() {
        if clip.parents[j].is_some() || clip.parents.contains(&Some(j)) {
            dot(pixmap, at, 2.5, colour);
        }
    }
    if let Some(contacts) = &clip.contacts {
        for (k, &on) in contacts.get(frame).copied().unwrap_or_default().iter().enumerate() {
            if on {
                dot(pixmap, joints[clip.feet[k]], 4.5, [255, 255, 255]);
                dot(pixmap, joints[clip.feet[k]], 2.5, colour);
            }
        }
    }
}

/// A default filmstrip of feature clips `(name, frame-major features)` that share a frame time and a
/// placement: an input and what a command made of it.
pub fn write_features(
    path: &std::path::Path,
    clips: &[(&str, &[f32])],
    frame_time: f64,
    placement: manifold_motion::features::Placement,
) -> Result<()> {
    let views: Vec<ViewClip> =
        clips.iter().map(|(name, data)| ViewClip::from_features(name, data, frame_time, placement)).collect();
    write(&views, Filmstrip::default(), path)
}

/// Writes the filmstrip as PNG, atomically.
pub fn write(clips: &[ViewClip], strip: Filmstrip, path: &std::path::Path) -> Result<()> {
    let bytes = render(clips, strip)?.encode_png().map_err(|e| Error::Render(e.to_string()))?;
    manifold_motion::fsutil::write_atomic(path, &bytes).map_err(|source| Error::Io { path: path.into(), source })
}
