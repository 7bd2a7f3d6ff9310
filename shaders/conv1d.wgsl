// 1-D convolution over frames with zero "same" padding (cross-correlation, as PyTorch conv1d;
// Holden's Theano weights are loaded time-reversed, spec §1.5):
//   y[n,o,t]  = b[o] + sum_{i,k} w[o,i,k] * x[n,i,t+k-pad]          pad = (width-1)/2
//   dx[n,i,t] = sum_{o,k} w[o,i,k] * dy[n,o,t-k+pad]                (= correlation with w flipped)
//   dw[o,i,k] = sum_{n,t} dy[n,o,t] * x[n,i,t+k-pad]
//   db[o]     = sum_{n,t} dy[n,o,t]
//
// Register blocking for lavapipe, where memory access is the limit: each invocation owns four
// consecutive frames (or taps) of eight channels. The row it slides along costs one load per step,
// kept as a vec4 window; the eight weights (or output gradients) it multiplies come from a copy
// blocked by pack.wgsl as two vec4s that every lane shares. Every sum runs in a fixed order.

struct Params {
    batch: u32,
    c_in: u32,
    c_out: u32,
    frames: u32,
    width: u32,
    pad: u32,
    accumulate: u32, // backward_weight/backward_bias: 1 adds to the gradient instead of overwriting
    _padding: u32,
}

const WG: u32 = 64u;
const BLOCK: u32 = 8u; // channels per invocation

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;         // x (forward, backward_weight) or dy (backward_input)
@group(0) @binding(2) var<storage, read> packed: array<vec4<f32>>; // pack.wgsl: weights, or dy for backward_weight
@group(0) @binding(3) var<storage, read> bias: array<f32>;        // (c_out)
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;   // y (forward) or dx (backward_input)
@group(0) @binding(5) var<storage, read> grad_out: array<f32>;    // dy: (batch, c_out, frames), backward_bias
@group(0) @binding(6) var<storage, read_write> grad_weight: array<f32>; // (c_out, c_in, width)
@group(0) @binding(7) var<storage, read_write> grad_bias: array<f32>;   // (c_out)

// src[row + t], zero outside [0, frames).
fn src_at(row: u32, t: i32) -> f32 {
    let last = i32(params.frames) - 1;
    let v = src[row + u32(clamp(t, 0, last))];
    return select(0.0, v, t >= 0 && t <= last);
}

// Correlates src (c_src channels) with packed weights into dst (c_dst channels) for one
// invocation's four frames and eight destination channels:
//   dst[n,d,t] = b[d] + sum_{s,k} packed[block][s][k][d - 8 block] * src[n,s,t+k-pad]
// forward packs w as is; backward_input packs it transposed and time-reversed.
fn correlate(quad: u32, block: u32, n: u32, c_src: u32, c_dst: u32, b: array<f32, 8>) {
    let t0 = i32(quad * 4u);
    let pad = i32(params.pad);
    let width = params.width;
    let d0 = block * BLOCK;
    var acc0 = vec4<f32>(0.0);
    var acc1 = vec4<f32>(0.0);
    var acc2 = vec4<f32>(0.0);
    var acc3 = vec4<f32>(0.0);
    var acc4 = vec4<f32>(0.0);
    var acc5 = vec4<f32>(0.0);
    var acc6 = vec4<f32>(0.0);
    var acc7 = vec4<f32>(0.0);
    for (var s = 0u; s < c_src; s++) {
        let row = (n * c_src + s) * params.frames;
        var w = 2u * (block * c_src + s) * width;
        var win = vec4<f32>(0.0, src_at(row, t0 - pad), src_at(row, t0 - pad + 1), src_at(row, t0 - pad + 2));
        for (var k = 0u; k < width; k++) {
            win = vec4<f32>(win.yzw, src_at(row, t0 - pad + 3 + i32(k)));
            let lo = packed[w];
            let hi = packed[w + 1u];
            w += 2u;
            acc0 += lo.x * win;
            acc1 += lo.y * win;
            acc2 += lo.z * win;
            acc3 += lo.w * win;
            acc4 += hi.x * win;
            acc5 += hi.y * win;
            acc6 += hi.z * win;
            acc7 += hi.w * win;
        }
    }
    let accs = array<vec4<f32>, 8>(acc0, acc1, acc2, acc3, acc4, acc5, acc6, acc7);
    for (var j = 0u; j < BLOCK; j++) {
        let d = d0 + j;
        if (d >= c_dst) {
            break;
        }
        let row = (n * c_dst + d) * params.frames;
        for (var f = 0u; f < 4u; f++) {
            let t = u32(t0) + f;
            if (t < params.frames) {
                dst[row + t] = accs[j][f] + b[j];
            }
        }
    }
}

// grid: (frame quads / WG, c_out blocks, batch)
@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x * 4u >= params.frames) {
        return;
    }
    var b = array<f32, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var j = 0u; j < BLOCK; j++) {
        b[j] = bias[min(id.y * BLOCK + j, params.c_out - 1u)];
    }
    correlate(id.x, id.y, id.z, params.c_in, params.c_out, b);
}

// grid: (frame quads / WG, c_in blocks, batch)
@compute @workgroup_size(WG)
fn backward_input(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x * 4u >= params.frames) {
        return;
    }
    let zero = array<f32, 8>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    correlate(id.x, id.y, id.z, params.c_out, params.c_in, zero);
}

// grid: (c_in * tap quads / WG, c_out blocks, 1). Each invocation owns taps k0..k0+3 of one input
// channel for eight output channels and sums over batch and frames in order; packed holds dy
// blocked by pack.wgsl mode 0.
@compute @workgroup_size(WG)
fn backward_weight(@builtin(global_invocation_id) id: vec3<u32>) {
    let quads = (params.width + 3u) / 4u;
    if (id.x >= params.c_in * quads) {
        return;
    }
    let i = id.x / quads;
    let k0 = i32((id.x % quads) * 4u);
    let o0 = id.y * BLOCK;
    let blocks = (params.c_out + BLOCK - 1u) / BLOCK;
    let shift = k0 - i32(params.pad);
    var acc0 = vec4<f32>(0.0);
    var acc1 = vec4<f32>(0.0);
    var acc2 = vec4<f32>(0.0);
    var acc3 = vec4<f32>(0.0);
    var acc4 = vec4<f32>(0.0);
    var acc5 = vec4<f32>(0.0);
    var acc6 = vec4<f32>(0.0);
    var acc7 = vec4<f32>(0.0);
    for (var n = 0u; n < params.batch; n++) {
        let row = (n * params.c_in + i) * params.frames;
        var g = 2u * (n * blocks + id.y) * params.frames;
        var win = vec4<f32>(0.0, src_at(row, shift), src_at(row, shift + 1), src_at(row, shift + 2));
        for (var t = 0u; t < params.frames; t++) {
            win = vec4<f32>(win.yzw, src_at(row, shift + 3 + i32(t)));
            let lo = packed[g];
            let hi = packed[g + 1u];
            g += 2u;
            acc0 += lo.x * win;
            acc1 += lo.y * win;
            acc2 += lo.z * win;
            acc3 += lo.w * win;
            acc4 += hi.x * win;
            acc5 += hi.y * win;
            acc6 += hi.z * win;
            acc7 += hi.w * win;
        }
    }
    let accs = array<vec4<f32>, 8>(acc0, acc1, acc2, acc3, acc4, acc5, acc6, acc7);
    for (var j = 0u; j < BLOCK; j++) {
        let o = o0 + j;
        if (o >= params.c_out) {
            break;
        }
        for (var f = 0u; f < 4u; f++) {
            let k = u32(k0) + f;
            if (k < params.width) {
                let index = (o * params.c_in + i) * params.width + k;
                let previous = select(0.0, grad_weight[index], params.accumulate != 0u);
                grad_weight[index] = previous + accs[j][f];
            }
        }
    }
}

// grid: (c_out / WG, 1, 1)
@compute @workgroup_size(WG)
fn backward_bias(@builtin(global_invocation_id) id: vec3<u32>) {
    let o = id.x;
    if (o >= params.c_out) {
        return;
    }
    var sum = 0.0;
    for (var n = 0u; n < params.batch; n++) {
        let row = (n * params.c_out + o) * params.frames;
        for (var t = 0u; t < params.frames; t++) {
            sum += grad_out[row + t];
        }
    }
    let previous = select(0.0, grad_bias[o], params.accumulate != 0u);
    grad_bias[o] = previous + sum;
}
