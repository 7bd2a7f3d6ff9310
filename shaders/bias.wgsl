// A per-channel bias added in place, for layers whose bias is not fused into a conv: the tied
// decoder of the 2016 CAE (y = conv(x, W~) + b) and the 2015 inverse projection, which subtracts
// the encoder's bias before the tied convolution (scale = -1):
//   forward:   x[n, c, t] += scale * b[c]
//   backward:  db[c] (+)= scale * sum_{n, t} dy[n, c, t]     (overwrites unless accumulate)

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    accumulate: u32,
    scale: f32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> x: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read> dy: array<f32>;
@group(0) @binding(4) var<storage, read_write> db: array<f32>;

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = id.x + id.y * groups.x * WG;
    if (i >= params.batch * params.channels * params.frames) {
        return;
    }
    let c = (i / params.frames) % params.channels;
    x[i] += params.scale * b[c];
}

// One invocation per channel; the sum runs in the same order as the CPU reference.
@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = id.x;
    if (c >= params.channels) {
        return;
    }
    var sum = 0.0;
    for (var n = 0u; n < params.batch; n++) {
        let row = (n * params.channels + c) * params.frames;
        for (var t = 0u; t < params.frames; t++) {
            sum += dy[row + t];
        }
    }
    var total = params.scale * sum;
    if (params.accumulate != 0u) {
        total += db[c];
    }
    db[c] = total;
}
