//! The BVH writer: the hierarchy depth first, then a row a frame, every number at full precision.

use std::path::Path;

use glam::Vec3;

use crate::skeleton::{Channel, Motion, Skeleton, degrees_from_rotation};

/// BVH text for `motion`, every number at full f32 precision (Rust's shortest round-trip form). The
/// joints are written depth first, children in index order, whatever order the skeleton holds them
/// in, and each frame's values follow the hierarchy's order.
pub fn to_string(motion: &Motion) -> String {
    use std::fmt::Write;
    let order = depth_first(&motion.skeleton);
    let mut out = String::from("HIERARCHY\n");
    write_hierarchy(&mut out, &motion.skeleton, &order);
    let _ = writeln!(out, "MOTION\nFrames: {}\nFrame Time: {}", motion.frames(), motion.frame_time);
    let mut row = String::new();
    for f in 0..motion.frames() {
        row.clear();
        write_row(&mut row, motion, f, &order);
        out.push_str(row.trim_end());
        out.push('\n');
    }
    out
}

/// The joints of `skeleton` depth first from each root, children in index order.
fn depth_first(skeleton: &Skeleton) -> Vec<usize> {
    let mut order: Vec<usize> = Vec::with_capacity(skeleton.len());
    let mut stack: Vec<usize> = (0..skeleton.len()).rev().filter(|&j| skeleton.joints[j].parent.is_none()).collect();
    while let Some(j) = stack.pop() {
        order.push(j);
        let mut children: Vec<usize> = skeleton.children(j).collect();
        children.reverse();
        stack.extend(children);
    }
    order
}

/// How many parents joint `j` has above it.
fn depth(skeleton: &Skeleton, mut j: usize) -> usize {
    let mut d = 0;
    while let Some(p) = skeleton.joints[j].parent {
        d += 1;
        j = p;
    }
    d
}

/// The HIERARCHY section's joints in `order`, each closed when the next is not its child.
fn write_hierarchy(out: &mut String, skeleton: &Skeleton, order: &[usize]) {
    use std::fmt::Write;
    let mut open: Vec<usize> = Vec::new();
    for &j in order {
        let joint = &skeleton.joints[j];
        while let Some(&top) = open.last() {
            if Some(top) == joint.parent {
                break;
            }
            close_joint(out, skeleton, top, depth(skeleton, top));
            open.pop();
        }
        let indent = "\t".repeat(depth(skeleton, j));
        let keyword = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let o = joint.offset;
        let _ = writeln!(out, "{indent}{keyword} {}\n{indent}{{\n{indent}\tOFFSET {} {} {}", joint.name, o.x, o.y, o.z);
        let names: Vec<_> = joint.channels.iter().map(|c| c.bvh_name()).collect();
        let _ = writeln!(out, "{indent}\tCHANNELS {} {}", names.len(), names.join(" "));
        open.push(j);
    }
    while let Some(top) = open.pop() {
        close_joint(out, skeleton, top, depth(skeleton, top));
    }
}

/// Frame `f`'s channel values, each followed by a space, the joints in `order`.
fn write_row(row: &mut String, motion: &Motion, f: usize, order: &[usize]) {
    use std::fmt::Write;
    let (t, r) = (motion.local_translations(f), motion.local_rotations(f));
    for &j in order {
        let joint = &motion.skeleton.joints[j];
        let rotation_order: Vec<Channel> = joint.rotation_order().collect();
        let angles = <[Channel; 3]>::try_from(rotation_order).map(|o| degrees_from_rotation(o, r[j])).ok();
        let mut next_angle = angles.into_iter().flatten();
        for channel in &joint.channels {
            let value = match channel {
                Channel::PositionX => t[j].x,
                Channel::PositionY => t[j].y,
                Channel::PositionZ => t[j].z,
                _ => next_angle.next().unwrap_or(0.0) as f32,
            };
            let _ = write!(row, "{value} ");
        }
    }
}

fn close_joint(out: &mut String, skeleton: &Skeleton, joint: usize, depth: usize) {
    use std::fmt::Write;
    let indent = "\t".repeat(depth);
    let has_children = skeleton.children(joint).next().is_some();
    if let Some(e) = skeleton.joints[joint].end_site.or((!has_children).then_some(Vec3::ZERO)) {
        let _ =
            writeln!(out, "{indent}\tEnd Site\n{indent}\t{{\n{indent}\t\tOFFSET {} {} {}\n{indent}\t}}", e.x, e.y, e.z);
    }
    let _ = writeln!(out, "{indent}}}");
}

/// Writes `motion` to `path` atomically (a temporary file beside it, then a rename).
pub fn write(motion: &Motion, path: &Path) -> std::io::Result<()> {
    crate::fsutil::write_atomic(path, to_string(motion).as_bytes())
}
