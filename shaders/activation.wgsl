// Element-wise activations and their derivatives (Holden 2016 §1.5 ReLU; Holden 2015 tanh and the
// atanh inverse projection):
//   relu:  y = max(x, 0)          dx = dy * (x > 0)
//   tanh:  y = tanh(x)            dx = dy * (1 - tanh(x)^2)
//   atanh: y = atanh(clamp(x, -L, L))   dx = dy / (1 - x^2) inside, 0 outside; L = ATANH_LIMIT.
//          The 2015 decoder feeds a lower layer's reconstruction, which is not bounded, into atanh;
//          the clamp keeps it finite (atanh(L) = 3.8) instead of NaN.

struct Params {
    count: u32,
    kind: u32, // 0 relu, 1 tanh, 2 atanh (manifold_core::ops::activation::Activation)
    _p0: u32,
    _p1: u32,
}

const WG: u32 = 64u;
const ATANH_LIMIT: f32 = 0.999; // manifold_core::ops::activation::ATANH_LIMIT

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read> dy: array<f32>;
@group(0) @binding(4) var<storage, read_write> dx: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.count) {
        return;
    }
    let v = x[i];
    switch params.kind {
        case 0u: { y[i] = max(v, 0.0); }
        case 1u: { y[i] = tanh(v); }
        default: {
            let c = clamp(v, -ATANH_LIMIT, ATANH_LIMIT);
            y[i] = 0.5 * log((1.0 + c) / (1.0 - c));
        }
    }
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.count) {
        return;
    }
    let v = x[i];
    let g = dy[i];
    switch params.kind {
        case 0u: { dx[i] = select(0.0, g, v > 0.0); }
        case 1u: {
            let t = tanh(v);
            dx[i] = g * (1.0 - t * t);
        }
        default: { dx[i] = select(0.0, g / (1.0 - v * v), abs(v) < ATANH_LIMIT); }
    }
}
