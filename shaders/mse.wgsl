// Mean squared error (Holden 2016 §1.6: a mean over batch x channels x frames):
//   loss = scale * sum_i (p[i] - t[i])^2,   scale = 1/count for the mean
//   dp[i] = scale * 2 * (p[i] - t[i])
// forward writes one partial sum per chunk of consecutive elements, in order; reduce.wgsl adds
// them in order and applies the scale, so the loss has the same bits on every run.

struct Params {
    count: u32,
    chunk: u32, // elements per partial sum
    scale: f32,
    _p0: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> prediction: array<f32>;
@group(0) @binding(2) var<storage, read> target_: array<f32>;
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;
@group(0) @binding(4) var<storage, read_write> grad: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let p = flat(id, groups);
    let start = p * params.chunk;
    if (start >= params.count) {
        return;
    }
    let end = min(start + params.chunk, params.count);
    var sum = 0.0;
    for (var i = start; i < end; i++) {
        let d = prediction[i] - target_[i];
        sum += d * d;
    }
    partials[p] = sum;
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i < params.count) {
        grad[i] = params.scale * 2.0 * (prediction[i] - target_[i]);
    }
}
