//! The npz reader (zip of npy arrays) on arbitrary bytes: a value or an error, never a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_model::npz;

fuzz_target!(|data: &[u8]| {
    if let Ok(arrays) = npz::parse(std::io::Cursor::new(data), Path::new("fuzz.npz")) {
        for array in arrays.values() {
            assert_eq!(array.data.len(), array.shape.iter().product::<usize>());
        }
    }
});
