// L1 penalty, for weights (Holden 2016 §1.6: 0.01 * mean|W| per layer, averaged over layers, so
// scale = gamma / len) and for activations (Holden 2015: alpha * ||Phi(X)||_1):
//   loss = scale * sum_i |x[i]|
//   grad[i] += scale * sign(x[i])        (sign(0) = 0; added to the gradient already there)
// forward writes ordered partial sums; reduce.wgsl adds them and applies the scale.

struct Params {
    count: u32,
    chunk: u32,
    scale: f32,
    _p0: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> partials: array<f32>;
@group(0) @binding(3) var<storage, read_write> grad: array<f32>;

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
        sum += abs(x[i]);
    }
    partials[p] = sum;
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i < params.count) {
        grad[i] += params.scale * sign(x[i]);
    }
}
