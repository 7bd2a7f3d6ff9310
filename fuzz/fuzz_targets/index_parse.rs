//! The search index reader on arbitrary bytes: a value or an error, never a panic; whatever it
//! accepts answers a query.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_model::search::Index;

fuzz_target!(|data: &[u8]| {
    if let Ok(index) = Index::parse(data, Path::new("fuzz.safetensors")) {
        assert!(index.window_file.iter().all(|&f| (f as usize) < index.files.len()));
        index.nearest(&vec![0.0; index.dim], 3);
    }
});
