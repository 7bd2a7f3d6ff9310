//! The third-party `bvh_anim` parser on arbitrary bytes, as evidence for the
//! keep-or-replace decision recorded in the README: every panic, abort or
//! sanitizer report here is one a user's file could trigger.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = bvh_anim::from_bytes(data);
});
