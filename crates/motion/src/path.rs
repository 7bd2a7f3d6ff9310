//! Paths drawn on the ground, and the root trajectory a character follows along one: the input of
//! synthesis (spec §1.9, step 1).
//!
//! A path file is JSON, points in centimetres on the ground plane (x to the side, z forward, y up),
//! each with an optional walking speed in metres per second and an optional wait in seconds:
//!
//! ```json
//! { "speed": 1.3,
//!   "points": [ { "x": 0, "z": 0 }, { "x": 0, "z": 400, "speed": 1.6 }, { "x": 300, "z": 600, "wait": 1.5 } ] }
//! ```
//!
//! The speed is interpolated along the path between the points that give one; points without one
//! take the file's `speed`, then the caller's default. A point's `wait` stands the character still
//! there for that long.

use std::path::Path as FilePath;

use glam::Vec3;

use crate::error::{Error, Result};
use crate::features::{Placement, gaussian_filter};

/// Largest path file read, and most points in one.
pub const MAX_BYTES: u64 = 16 << 20;
pub const MAX_POINTS: usize = 100_000;
/// Fastest speed accepted, in m/s (a sprint).
pub const MAX_SPEED: f64 = 12.0;
/// Longest motion a path may ask for, in seconds; checked before any frame is allocated.
pub const MAX_SECONDS: f64 = 3600.0;

#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point {
    pub x: f64,
    pub z: f64,
    /// m/s.
    #[serde(default)]
    pub speed: Option<f64>,
    /// Seconds standing at this point.
    #[serde(default)]
    pub wait: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundPath {
    #[serde(default)]
    pub speed: Option<f64>,
    pub points: Vec<Point>,
}

/// The presets of `manifold synth --preset`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    Straight,
    Circle,
    Figure8,
    Zigzag,
    StopGo,
}

impl Preset {
    pub const ALL: [Preset; 5] = [Preset::Straight, Preset::Circle, Preset::Figure8, Preset::Zigzag, Preset::StopGo];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Straight => "straight",
            Preset::Circle => "circle",
            Preset::Figure8 => "figure8",
            Preset::Zigzag => "zigzag",
            Preset::StopGo => "stop-go",
        }
    }

    pub fn parse(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The preset as a path walked at `speed` m/s for about `seconds`.
    pub fn path(self, speed: f64, seconds: f64) -> GroundPath {
        let length = speed * seconds * 100.0; // cm
        let point = |x: f64, z: f64| Point { x, z, speed: None, wait: None };
        let points = match self {
            Preset::Straight => vec![point(0.0, 0.0), point(0.0, length)],
            Preset::Circle => {
                let r = length / std::f64::consts::TAU;
                (0..=96)
                    .map(|k| k as f64 / 96.0 * std::f64::consts::TAU)
                    .map(|a| point(r - r * a.cos(), r * a.sin()))
                    .collect()
            }
            Preset::Figure8 => {
                // Two circles, left then right, each half the length.
                let r = length / (2.0 * std::f64::consts::TAU);
                let mut p: Vec<Point> = (0..=64)
                    .map(|k| k as f64 / 64.0 * std::f64::consts::TAU)
                    .map(|a| point(r - r * a.cos(), r * a.sin()))
                    .collect();
                p.extend(
                    (1..=64)
                        .map(|k| k as f64 / 64.0 * std::f64::consts::TAU)
                        .map(|a| point(-r + r * a.cos(), r * a.sin())),
                );
                p
            }
            Preset::Zigzag => {
                // Legs of about 2 m at ±30° from straight ahead.
                let legs = (length / 200.0).round().max(2.0) as usize;
                let (dx, dz) = (200.0 * 0.5, 200.0 * 0.866);
                (0..=legs).map(|k| point(if k % 2 == 1 { dx } else { 0.0 }, k as f64 * dz)).collect()
            }
            Preset::StopGo => {
                // Walk a third, stand 1.5 s, walk a third, stand, walk the rest.
                let wait = |z: f64| Point { x: 0.0, z, speed: None, wait: Some(1.5) };
                let third = (length - 3.0 * speed * 100.0).max(length / 2.0) / 3.0;
                vec![point(0.0, 0.0), wait(third), wait(2.0 * third), point(0.0, 3.0 * third)]
            }
        };
        GroundPath { speed: None, points }
    }
}

fn bad(path: &FilePath, problem: String) -> Error {
    Error::Unusable { path: path.into(), problem }
}

impl GroundPath {
    /// Reads and checks a path file.
    pub fn read(path: &FilePath) -> Result<GroundPath> {
        let io = |source| Error::Io { path: path.into(), source };
        let size = std::fs::metadata(path).map_err(io)?.len();
        if size > MAX_BYTES {
            return Err(bad(path, format!("{size} bytes; a path file is at most {MAX_BYTES}")));
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        GroundPath::parse(&text, path)
    }

    /// A path from the text of a path file (at most `MAX_BYTES`); `path` names it in errors.
    pub fn parse(text: &str, path: &FilePath) -> Result<GroundPath> {
        if text.len() as u64 > MAX_BYTES {
            return Err(bad(path, format!("{} bytes; a path file is at most {MAX_BYTES}", text.len())));
        }
        let parsed: GroundPath = serde_json::from_str(text).map_err(|e| {
            bad(
                path,
                format!("{e}; expected {{\"points\": [{{\"x\": cm, \"z\": cm, \"speed\": m/s?, \"wait\": s?}}, …]}}"),
            )
        })?;
        parsed.check().map_err(|problem| bad(path, problem))?;
        Ok(parsed)
    }

    /// At least two points, finite coordinates, no point repeated after the one before it, speeds in
    /// (0, MAX_SPEED], waits ≥ 0.
    pub fn check(&self) -> std::result::Result<(), String> {
        let n = self.points.len();
        if n < 2 {
            return Err(format!("{n} point(s); a path needs at least 2"));
        }
        if n > MAX_POINTS {
            return Err(format!("{n} points; at most {MAX_POINTS}"));
        }
        let speed_ok = |s: f64| s.is_finite() && s > 0.0 && s <= MAX_SPEED;
        if let Some(s) = self.speed.filter(|&s| !speed_ok(s)) {
            return Err(format!("speed {s} m/s; it must be in (0, {MAX_SPEED}]"));
        }
        for (i, p) in self.points.iter().enumerate() {
            if !(p.x.is_finite() && p.z.is_finite()) || p.x.abs() > 1e8 || p.z.abs() > 1e8 {
                return Err(format!("point {i} is ({}, {}); coordinates must be finite centimetres", p.x, p.z));
            }
            if let Some(s) = p.speed.filter(|&s| !speed_ok(s)) {
                return Err(format!("point {i}: speed {s} m/s; it must be in (0, {MAX_SPEED}]"));
            }
            if let Some(w) = p.wait.filter(|w| !(w.is_finite() && (0.0..=3600.0).contains(w))) {
                return Err(format!("point {i}: wait {w} s; it must be in [0, 3600]"));
            }
            if i > 0 {
                let q = self.points[i - 1];
                if (p.x - q.x).hypot(p.z - q.z) < 1e-6 {
                    return Err(format!("point {i} repeats point {} at ({}, {})", i - 1, p.x, p.z));
                }
            }
        }
        Ok(())
    }

    /// An upper bound on the seconds walking the path takes at its speeds (`default_speed` m/s where
    /// it states none), waits included.
    pub fn seconds_at_most(&self, default_speed: f64) -> f64 {
        let slowest = self
            .points
            .iter()
            .filter_map(|p| p.speed)
            .chain([self.speed.unwrap_or(default_speed)])
            .fold(f64::INFINITY, f64::min);
        let waits: f64 = self.points.iter().filter_map(|p| p.wait).sum();
        self.length_cm() / 100.0 / slowest.max(1e-9) + waits
    }

    pub fn length_cm(&self) -> f64 {
        self.points.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].z - w[0].z)).sum()
    }
}

/// The root motion along a path: feature channels (vx, vz, ω) per frame, where the character stands
/// at the start, and the ground positions it passes.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// `(3, frames)`: root velocity x, z (units/frame, root frame) and yaw velocity (rad/frame).
    pub root: Vec<f32>,
    pub placement: Placement,
    /// Requested ground speed per frame, m/s.
    pub speed: Vec<f32>,
    /// The path's points in canonical units on the ground, for measuring how closely it was followed.
    pub polyline: Vec<Vec3>,
    pub frames: usize,
}

/// Walks `path` at `fps`: positions sampled along the polyline at the speed profile (`default_speed`
/// m/s where the file gives none), standing through waits, for at most `seconds` (and never past
/// [`MAX_SECONDS`]; check [`GroundPath::seconds_at_most`] first to refuse a longer path); the heading is the
/// direction of travel smoothed as the features smooth theirs (σ = 20 frames). Distances are
/// converted to canonical units at `cm_per_unit`.
pub fn trajectory(
    path: &GroundPath,
    default_speed: f64,
    seconds: Option<f64>,
    fps: f64,
    cm_per_unit: f64,
) -> Trajectory {
    let seconds = seconds.unwrap_or(MAX_SECONDS).min(MAX_SECONDS);
    let limit = (seconds * fps).round() as usize + 1;
    let (positions, mut speeds) = Measured::new(path, default_speed).walk(fps, limit, cm_per_unit);
    let frames = positions.len();
    let heading = headings(&positions);
    let n = frames.saturating_sub(1).max(1);
    let mut root = vec![0.0f32; 3 * n];
    for t in 0..frames.saturating_sub(1) {
        let v = positions[t + 1] - positions[t];
        let local = glam::Quat::from_rotation_y(-heading[t + 1]) * v;
        root[t] = local.x;
        root[n + t] = local.z;
        root[2 * n + t] = wrap(heading[t] - heading[t + 1]);
    }
    speeds.truncate(n);
    speeds.resize(n, 0.0);
    let on_ground = |p: &Point| Vec3::new((p.x / cm_per_unit) as f32, 0.0, (p.z / cm_per_unit) as f32);
    Trajectory {
        root,
        placement: Placement { floor: 0.0, heading: heading[0], origin: positions[0], ..Placement::default() },
        speed: speeds,
        polyline: path.points.iter().map(on_ground).collect(),
        frames: n,
    }
}

/// A path measured along its length: the arc length at each point, and the speeds the points state.
struct Measured<'a> {
    points: &'a [Point],
    /// Arc length at each point, in the path's centimetres.
    arc: Vec<f64>,
    /// `(arc length, m/s)` at each point that states a speed.
    stated: Vec<(f64, f64)>,
    /// The speed where no point states one.
    fallback: f64,
}

impl<'a> Measured<'a> {
    fn new(path: &'a GroundPath, default_speed: f64) -> Self {
        let points = &path.points[..];
        let mut arc = vec![0.0f64];
        for w in points.windows(2) {
            arc.push(arc[arc.len() - 1] + (w[1].x - w[0].x).hypot(w[1].z - w[0].z));
        }
        let stated = points.iter().zip(&arc).filter_map(|(p, &a)| p.speed.map(|s| (a, s))).collect();
        Measured { points, arc, stated, fallback: path.speed.unwrap_or(default_speed) }
    }

    fn total(&self) -> f64 {
        self.arc[self.arc.len() - 1]
    }

    /// The speed at arc length `a`, interpolated between the points that state one.
    fn speed_at(&self, a: f64) -> f64 {
        let stated = &self.stated;
        match stated.iter().position(|&(at, _)| at >= a) {
            _ if stated.is_empty() => self.fallback,
            Some(0) => stated[0].1,
            None => stated[stated.len() - 1].1,
            Some(k) => {
                let ((a0, s0), (a1, s1)) = (stated[k - 1], stated[k]);
                s0 + (s1 - s0) * (a - a0) / (a1 - a0).max(1e-9)
            }
        }
    }

    /// The ground position `(x, z)` at arc length `a`.
    fn at(&self, a: f64) -> (f64, f64) {
        let (arc, pts) = (&self.arc, self.points);
        let k = arc.partition_point(|&x| x <= a).clamp(1, pts.len() - 1);
        let u = ((a - arc[k - 1]) / (arc[k] - arc[k - 1]).max(1e-9)).clamp(0.0, 1.0);
        (pts[k - 1].x + u * (pts[k].x - pts[k - 1].x), pts[k - 1].z + u * (pts[k].z - pts[k - 1].z))
    }

    /// The positions (canonical units, on the ground) and requested speeds (m/s) frame by frame, at
    /// most `limit` frames: standing through each wait, and one frame more at the end.
    fn walk(&self, fps: f64, limit: usize, cm_per_unit: f64) -> (Vec<Vec3>, Vec<f32>) {
        let (pts, arc, total) = (self.points, &self.arc, self.total());
        let mut positions = Vec::new();
        let mut speeds = Vec::new();
        let mut a = 0.0f64;
        let mut next_point = 1;
        let mut waiting = pts[0].wait.map_or(0, |w| (w * fps).round() as usize);
        while positions.len() < limit {
            let (x, z) = self.at(a);
            positions.push(Vec3::new((x / cm_per_unit) as f32, 0.0, (z / cm_per_unit) as f32));
            if a >= total && waiting == 0 {
                speeds.push(0.0);
                break;
            }
            if waiting > 0 {
                waiting -= 1;
                speeds.push(0.0);
                continue;
            }
            let s = self.speed_at(a);
            speeds.push(s as f32);
            let before = a;
            a = (a + s * 100.0 / fps).min(total);
            // Passing a point with a wait stops there.
            while next_point < pts.len() && arc[next_point] <= a {
                if let Some(w) = pts[next_point].wait.filter(|&w| w > 0.0 && arc[next_point] > before) {
                    a = arc[next_point];
                    waiting = (w * fps).round() as usize;
                    next_point += 1;
                    break;
                }
                next_point += 1;
            }
        }
        (positions, speeds)
    }
}

/// The heading (yaw, radians) at each of `positions`: the direction of travel, held through stops,
/// smoothed.
fn headings(positions: &[Vec3]) -> Vec<f32> {
    let frames = positions.len();
    let mut direction = vec![Vec3::Z; frames];
    let first = (1..frames).map(|t| positions[t] - positions[t - 1]).find(|d| d.length() > 1e-6).unwrap_or(Vec3::Z);
    let mut last = first.normalize();
    for t in 0..frames {
        let d = if t + 1 < frames { positions[t + 1] - positions[t] } else { Vec3::ZERO };
        if d.length() > 1e-6 {
            last = d.normalize();
        }
        direction[t] = last;
    }
    let smooth = gaussian_filter(&direction, 20.0);
    smooth.iter().map(|f| f.x.atan2(f.z)).collect()
}

fn wrap(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    a - two_pi * ((a + std::f32::consts::PI) / two_pi).floor()
}

/// Distance from `p` to the polyline on the ground plane.
pub fn distance_to(polyline: &[Vec3], p: Vec3) -> f32 {
    let p = Vec3::new(p.x, 0.0, p.z);
    polyline
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let u = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            (a + ab * u - p).length()
        })
        .fold(f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{self, CHANNELS};

    #[test]
    fn integrating_the_trajectory_retraces_the_path_at_its_speed() {
        for preset in Preset::ALL {
            let path = preset.path(1.3, 8.0);
            let t = trajectory(&path, 1.3, None, 60.0, 5.0);
            // Features with only the root's channels: to_world integrates them.
            let mut data = vec![0.0f32; t.frames * CHANNELS];
            for f in 0..t.frames {
                for (k, c) in layout::ROOT_MOTION.enumerate() {
                    data[f * CHANNELS + c] = t.root[k * t.frames + f];
                }
            }
            let world = crate::features::to_world(&data, t.placement, false);
            let joints = crate::canonical::JOINTS;
            for f in 0..t.frames {
                let d = distance_to(&t.polyline, world[f * joints]);
                assert!(d < 1e-2, "{}: frame {f} is {d} units off the path", preset.name());
            }
            let moving: Vec<usize> = (0..t.frames - 1).filter(|&f| t.speed[f] > 0.0).collect();
            let travelled: f32 = moving.iter().map(|&f| (world[(f + 1) * joints] - world[f * joints]).length()).sum();
            let speed = travelled * 5.0 / 100.0 * 60.0 / moving.len() as f32;
            assert!((speed - 1.3).abs() < 0.01, "{}: {speed} m/s", preset.name());
        }
    }

    #[test]
    fn bad_paths_say_what_is_wrong() {
        let p = |x: f64, z: f64| Point { x, z, speed: None, wait: None };
        let one = GroundPath { speed: None, points: vec![p(0.0, 0.0)] };
        assert!(one.check().unwrap_err().contains("at least 2"));
        let repeated = GroundPath { speed: None, points: vec![p(0.0, 0.0), p(0.0, 0.0)] };
        assert!(repeated.check().unwrap_err().contains("repeats point 0"));
        let nan = GroundPath { speed: None, points: vec![p(0.0, 0.0), p(f64::NAN, 1.0)] };
        assert!(nan.check().unwrap_err().contains("finite"));
        let fast = GroundPath { speed: Some(40.0), points: vec![p(0.0, 0.0), p(0.0, 1.0)] };
        assert!(fast.check().unwrap_err().contains("speed 40"));
        // 1000 km at 1 m/s: checkable before any frame exists.
        let far = GroundPath { speed: Some(1.0), points: vec![p(0.0, 0.0), p(0.0, 1e8)] };
        assert!(far.check().is_ok() && far.seconds_at_most(1.0) > MAX_SECONDS);
        let waits = GroundPath {
            speed: None,
            points: vec![Point { wait: Some(3000.0), ..p(0.0, 0.0) }, Point { wait: Some(3000.0), ..p(0.0, 1.0) }],
        };
        assert!(waits.seconds_at_most(1.3) > MAX_SECONDS);
    }
}
