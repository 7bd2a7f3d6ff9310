//! Manifold's own BVH reader on arbitrary bytes. Besides never panicking, whatever it accepts must
//! survive the writer: written and read again, the same joints, channels and frame count.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::bvh::{self, Limits};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let limits = Limits { max_bytes: 1 << 20, max_joints: 256, max_frames: 100_000 };
    let Ok(motion) = bvh::parse_with(&text, Path::new("fuzz.bvh"), limits) else { return };
    let _ = motion.global_positions();
    let written = bvh::to_string(&motion);
    let again = bvh::parse_with(&written, Path::new("written.bvh"), Limits::default())
        .unwrap_or_else(|e| panic!("the writer's output does not read back: {e}\n{written}"));
    assert_eq!(again.skeleton.len(), motion.skeleton.len());
    assert_eq!(again.frames(), motion.frames());
    for (a, b) in again.skeleton.joints.iter().zip(&motion.skeleton.joints) {
        assert_eq!((&a.name, a.parent, &a.channels, a.offset), (&b.name, b.parent, &b.channels, b.offset));
    }
});
