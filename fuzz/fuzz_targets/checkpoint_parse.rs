//! The checkpoint reader (safetensors plus Manifold's metadata) on arbitrary bytes: a value or an
//! error, never a panic, and whatever it accepts writes and reads back the same.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_model::Checkpoint;

fuzz_target!(|data: &[u8]| {
    let Ok(checkpoint) = Checkpoint::parse(data, Path::new("fuzz.safetensors")) else { return };
    let path = std::env::temp_dir().join(format!("manifold-fuzz-{}.safetensors", std::process::id()));
    if checkpoint.write(&path).is_ok() {
        let again = Checkpoint::read(&path).expect("a written checkpoint reads back");
        assert_eq!(again.params, checkpoint.params);
    }
});
