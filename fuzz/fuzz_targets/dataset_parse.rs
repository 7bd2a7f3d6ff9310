//! The dataset reader on arbitrary bytes: a value or an error, never a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::dataset;

fuzz_target!(|data: &[u8]| {
    if let Ok(data) = dataset::parse(data, Path::new("fuzz.safetensors")) {
        let _ = data.len();
    }
});
