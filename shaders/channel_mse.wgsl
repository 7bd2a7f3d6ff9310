// Mean squared error over a range of channels against a target of that range's shape: the editing
// costs that track given values (Holden 2016 §1.10 trajectory, 10 * mean((V[66:69] - traj)^2); §1.11
// content, mean((H - Φ(C))^2)):
//   loss = scale * sum_{n, c < count, t} (x[n, first + c, t] - target[n, c, t])^2,   scale = weight / (batch * count * frames)
//   dx[n, first + c, t] (+)= 2 * scale * (x - target)
// backward writes every element of dx: outside the range it leaves dx as it is when accumulating,
// and writes 0 otherwise, so the first cost of an editing step also clears the gradient.
// With `weighted`, each squared difference is multiplied by weights[i] (the target's shape), and the
// host divides by the weights' sum instead of the count: the mean over the values a fix keeps.

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    first: u32,
    count: u32,
    chunk: u32, // elements per partial sum
    accumulate: u32,
    weighted: u32,
    scale: f32,
    _p1: u32,
    _p2: u32,
    _p3: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> target_: array<f32>;
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;
@group(0) @binding(4) var<storage, read_write> dx: array<f32>;
@group(0) @binding(5) var<storage, read> weights: array<f32>;

fn weight_of(i: u32) -> f32 {
    if (params.weighted != 0u) {
        return weights[i];
    }
    return 1.0;
}

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

// Element i of the range, in target order, to its index in x.
fn source(i: u32) -> u32 {
    let per_item = params.count * params.frames;
    let n = i / per_item;
    let rest = i % per_item;
    return (n * params.channels + params.first) * params.frames + rest;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let p = flat(id, groups);
    let total = params.batch * params.count * params.frames;
    let start = p * params.chunk;
    if (start >= total) {
        return;
    }
    let end = min(start + params.chunk, total);
    var sum = 0.0;
    for (var i = start; i < end; i++) {
        let d = x[source(i)] - target_[i];
        sum += weight_of(i) * d * d;
    }
    partials[p] = sum;
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.channels * params.frames) {
        return;
    }
    let t = i % params.frames;
    let c = (i / params.frames) % params.channels;
    let n = i / (params.frames * params.channels);
    var g = 0.0;
    if (c >= params.first && c < params.first + params.count) {
        let j = (n * params.count + c - params.first) * params.frames + t;
        g = 2.0 * params.scale * weight_of(j) * (x[i] - target_[j]);
    }
    if (params.accumulate != 0u) {
        g += dx[i];
    }
    dx[i] = g;
}
