//! The automatic joint mapper on arbitrary BVH text: a map or a reason, never a panic; a map it finds
//! binds or is refused with an error, and writes as TOML that reads back to the same map; a reason
//! writes a template.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use manifold_motion::retarget::JointMap;
use manifold_motion::{automap, bvh};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(motion) = bvh::parse(&text, Path::new("fuzz.bvh")) else { return };
    match automap::find(&motion) {
        Ok(found) => {
            let _ = found.map.bind_motion(&motion, Path::new("fuzz.bvh"));
            let again = JointMap::parse_toml(&found.map.to_toml(), Path::new("auto.toml")).expect("a found map reads back");
            assert_eq!(again.sources, found.map.sources);
            assert_eq!(again.up, found.map.up);
            let _ = found.describe();
        }
        Err(unmapped) => {
            let _ = unmapped.template("fuzz.bvh");
        }
    }
});
