//! The joint-map TOML reader on arbitrary text: a value or an error, never a panic, and whatever
//! it accepts writes and reads back the same.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::retarget::JointMap;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(map) = JointMap::parse_toml(&text, Path::new("fuzz.toml")) else { return };
    let again = JointMap::parse_toml(&map.to_toml(), Path::new("fuzz.toml")).expect("a written map reads back");
    assert_eq!(again.to_toml(), map.to_toml());
});
