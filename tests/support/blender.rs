//! Blender as the real client of the BVH we write: `scripts/blender-check.py` imports a file
//! headlessly and compares every joint's world position with ours, frame by frame.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

/// Imports `bvh` into Blender and checks its joint positions against our reader's; panics with
/// Blender's report when they differ. Returns the report line.
pub fn check(blender: &str, name: &str, bvh: &Path) -> String {
    let motion = manifold_motion::bvh::read(bvh).unwrap();
    let positions = motion.global_positions();
    let joints: Vec<&str> = motion.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    let frames: Vec<Vec<[f32; 3]>> =
        positions.chunks(joints.len()).map(|f| f.iter().map(|p| p.to_array()).collect()).collect();
    // Blender works in f32, and turns each rotation into its bone's rest frame, which costs more
    // where a bone's rest direction lies near the axis its bone frames are built from: allow some
    // tens of ulps of the largest coordinate. (A Bandai run back on its own rig, whose rest pose
    // lays every bone along one axis, came to 0.0064 cm at the left toe in Blender, 1.3e-5 of its
    // 501 cm extent, where double-precision forward kinematics of the same file agrees with ours
    // within 0.0001 cm.)
    let extent = positions.iter().map(|p| p.abs().max_element()).fold(0.0f32, f32::max);
    let tolerance = format!("{}", 1e-4 + 3e-5 * f64::from(extent));
    let ours = bvh.with_extension("json");
    std::fs::write(&ours, serde_json::json!({ "joints": joints, "positions": frames }).to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/blender-check.py");
    let run = Command::new(blender)
        .args(["-b", "--factory-startup", "--python"])
        .arg(&script)
        .args(["--", bvh.to_str().unwrap(), ours.to_str().unwrap(), &tolerance])
        .output()
        .expect("blender runs");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let report = stdout
        .lines()
        .find(|l| l.starts_with("BLENDER-CHECK"))
        .unwrap_or_else(|| panic!("{name}: no report\n{stdout}\n{}", String::from_utf8_lossy(&run.stderr)))
        .to_string();
    assert!(run.status.success(), "{name}: Blender's joints differ from ours: {report}");
    report
}
