//! The dataset reader on arbitrary bytes: a value or an error, never a panic, and whatever it
//! accepts is usable to the end: every window and the file it names.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::dataset;

fuzz_target!(|data: &[u8]| {
    if let Ok(data) = dataset::parse(data, Path::new("fuzz.safetensors")) {
        for n in 0..data.len() {
            assert_eq!(data.window(n).len(), 73 * data.window);
            let _ = &data.files[data.window_file[n] as usize];
        }
    }
});
