//! The motion pipeline's pieces on an 8-second synthetic walk (481 frames at 60 fps), so the bench
//! needs no shared data: features, IK back onto the canonical skeleton, and BVH write and parse.

use std::path::Path;

use manifold_motion::bvh;
use manifold_motion::clip::{self, Target};
use manifold_motion::features::{self, Quirks};
use manifold_motion::synth::{self, Gait};

fn main() {
    divan::main();
}

fn walk() -> manifold_motion::retarget::CanonicalMotion {
    synth::walk(Gait::walk(11.0, 0.3)).motion
}

#[divan::bench]
fn features_extract(bencher: divan::Bencher) {
    let motion = walk();
    bencher.bench(|| features::extract(divan::black_box(&motion), Quirks::Corrected));
}

#[divan::bench]
fn ik_onto_canonical(bencher: divan::Bencher) {
    let f = features::extract(&walk(), Quirks::Corrected);
    let target = Target::canonical();
    bencher.bench(|| clip::to_motion(&f.data, f.frame_time, f.placement, &target).unwrap());
}

#[divan::bench]
fn bvh_write(bencher: divan::Bencher) {
    let f = features::extract(&walk(), Quirks::Corrected);
    let motion = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::canonical()).unwrap();
    bencher.bench(|| bvh::to_string(divan::black_box(&motion)));
}

#[divan::bench]
fn bvh_parse(bencher: divan::Bencher) {
    let f = features::extract(&walk(), Quirks::Corrected);
    let motion = clip::to_motion(&f.data, f.frame_time, f.placement, &Target::canonical()).unwrap();
    let text = bvh::to_string(&motion);
    bencher
        .counter(divan::counter::BytesCount::new(text.len()))
        .bench(|| bvh::parse(divan::black_box(&text), Path::new("bench.bvh")).unwrap());
}
