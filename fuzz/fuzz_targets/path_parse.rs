//! The ground-path file reader on arbitrary text: a value or an error, never a panic, and an
//! accepted path's length is finite.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::path::GroundPath;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(path) = GroundPath::parse(&text, Path::new("fuzz.json")) {
        assert!(path.length_cm().is_finite());
        let _ = path.seconds_at_most(1.3);
    }
});
