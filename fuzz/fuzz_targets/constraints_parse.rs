//! `manifold edit`'s constraints TOML on arbitrary text: a value or an error, never a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::constraints;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(pins) = constraints::parse(&text, Path::new("fuzz.toml")) {
        assert!(pins.len() <= constraints::MAX_PINS);
    }
});
