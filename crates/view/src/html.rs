//! The self-contained HTML viewer: `viewer.html` (plain JavaScript on a 2D canvas, kept in this
//! crate) with the clips inlined as JSON, so the file opens from disk with no network.
//!
//! Per clip, joint positions are stored relative to the root's ground point as little-endian int16
//! at a per-clip step, and the root's ground track as float32, both base64. A 10-minute clip of 22
//! joints at 60 fps is about 6.9 MB. Past [`MAX_FRAMES`] frames in all, every k-th frame is kept.

use base64::Engine;
use glam::Vec3;

use crate::scene::ViewClip;

const TEMPLATE: &str = include_str!("../viewer.html");
const SLOT: &str = "/*MANIFOLD_DATA*/null";

/// Frames over all clips past which the viewer file is decimated (30 minutes at 60 fps).
pub const MAX_FRAMES: usize = 108_000;

/// The viewer page and the decimation it used (1 = every frame).
pub fn page(clips: &[ViewClip], title: &str) -> (String, usize) {
    let total: usize = clips.iter().map(ViewClip::frames).sum();
    let every = total.div_ceil(MAX_FRAMES).max(1);
    let data: Vec<serde_json::Value> = clips.iter().map(|c| clip_json(c, every)).collect();
    let json = serde_json::json!({ "title": title, "clips": data, "palette": crate::png::PALETTE });
    (TEMPLATE.replacen(SLOT, &script_safe(&json.to_string()), 1), every)
}

/// JSON that can sit inside a `<script>` element whatever its strings hold (names come from files):
/// `<`, `>` and `&` become `\u` escapes, so no `</script>` or `<!--` can end or bend the element,
/// and so do U+2028 and U+2029. These characters only occur inside JSON strings, where the escapes
/// mean the same characters.
fn script_safe(json: &str) -> String {
    let mut out = String::with_capacity(json.len());
    for c in json.chars() {
        match c {
            '<' | '>' | '&' | '\u{2028}' | '\u{2029}' => out.push_str(&format!("\\u{:04x}", u32::from(c))),
            c => out.push(c),
        }
    }
    out
}

fn clip_json(clip: &ViewClip, every: usize) -> serde_json::Value {
    let b64 = |bytes: &[u8]| base64::engine::general_purpose::STANDARD.encode(bytes);
    let frames: Vec<usize> = (0..clip.frames()).step_by(every).collect();
    let ground = |f: usize| {
        let r = clip.frame(f)[clip.root];
        Vec3::new(r.x, 0.0, r.z)
    };
    let reach = frames
        .iter()
        .flat_map(|&f| clip.frame(f).iter().map(move |p| (*p - ground(f)).abs().max_element()))
        .fold(1e-6f32, f32::max);
    let step = reach / 32000.0;
    let mut pose = Vec::with_capacity(frames.len() * clip.joints() * 6);
    let mut track = Vec::with_capacity(frames.len() * 8);
    let mut contacts = Vec::with_capacity(frames.len());
    for &f in &frames {
        let g = ground(f);
        for p in clip.frame(f) {
            for v in (*p - g).to_array() {
                pose.extend(((v / step).round() as i16).to_le_bytes());
            }
        }
        track.extend(g.x.to_le_bytes());
        track.extend(g.z.to_le_bytes());
        if let Some(c) = &clip.contacts {
            let bits = c[f].iter().enumerate().fold(0u8, |acc, (k, &on)| acc | (u8::from(on) << k));
            contacts.push(bits);
        }
    }
    serde_json::json!({
        "name": clip.name,
        "fps": 1.0 / (clip.frame_time * every as f64),
        "frames": frames.len(),
        "source_frames": clip.frames(),
        "joints": clip.joints(),
        "parents": clip.parents.iter().map(|p| p.map_or(-1, |p| p as i64)).collect::<Vec<_>>(),
        "root": clip.root,
        "feet": clip.feet,
        "step": step,
        "pose": b64(&pose),
        "track": b64(&track),
        "contacts": clip.contacts.as_ref().map(|_| b64(&contacts)),
    })
}

#[cfg(test)]
mod tests {
    use super::script_safe;

    #[test]
    fn script_safe_json_means_the_same_and_holds_no_markup() {
        let hostile = "c</script><img src=x onerror=\"alert(1)\"><!-- & \u{2028}";
        let json = serde_json::json!({ "name": hostile }).to_string();
        let safe = script_safe(&json);
        assert!(!safe.contains(['<', '>', '&', '\u{2028}']), "{safe}");
        let back: serde_json::Value = serde_json::from_str(&safe).unwrap();
        assert_eq!(back["name"], hostile);
    }
}
