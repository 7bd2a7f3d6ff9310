// Inverted dropout (Srivastava et al. 2014; Holden 2016 §1.5, before every convolution):
//   keep[i] = uniform(hash(i, seed)) >= rate,   y[i] = keep[i] ? x[i] * scale : 0,   scale = 1/(1-rate)
//   dx[i] = keep[i] ? dy[i] * scale : 0
// except in the spared channels [spared_from, spared_to) of a (…, channels, frames) tensor, where
// y[i] = x[i] and dx[i] = dy[i]: an input dropout can leave some channels always seen.
// The mask is recomputed from the seed, never stored, so a step can be replayed exactly.

struct Params {
    count: u32,
    rate: f32,
    scale: f32,
    frames: u32,
    seed_lo: u32,
    seed_hi: u32,
    channels: u32,
    spared_from: u32,
    spared_to: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read> dy: array<f32>;
@group(0) @binding(4) var<storage, read_write> dx: array<f32>;

// Counter-based RNG, identical to manifold_core::rng::hash.
fn permute(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash(counter: u32) -> u32 {
    return permute(permute(counter ^ params.seed_lo) + params.seed_hi);
}

// 24 random bits as a float in [0, 1), exact in f32.
fn keep_scale(i: u32) -> f32 {
    let c = i / params.frames % params.channels;
    if (c >= params.spared_from && c < params.spared_to) {
        return 1.0;
    }
    let u = f32(hash(i) >> 8u) * (1.0 / 16777216.0);
    return select(0.0, params.scale, u >= params.rate);
}

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i < params.count) {
        y[i] = x[i] * keep_scale(i);
    }
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i < params.count) {
        dx[i] = dy[i] * keep_scale(i);
    }
}
