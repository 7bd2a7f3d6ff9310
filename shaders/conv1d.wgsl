// 1-D convolution over frames with zero "same" padding (cross-correlation, as PyTorch conv1d;
// Holden's Theano weights are loaded time-reversed, spec §1.5):
//   y[n,o,t]  = b[o] + sum_{i,k} w[o,i,k] * x[n,i,t+k-pad]          pad = (width-1)/2
//   dx[n,i,t] = sum_{o,k} w[o,i,k] * dy[n,o,t-k+pad]                (= correlation with w flipped)
//   dw[o,i,k] = sum_{n,t} dy[n,o,t] * x[n,i,t+k-pad]
//   db[o]     = sum_{n,t} dy[n,o,t]
//
// Register blocking for lavapipe, where memory access is the limit. Each invocation owns four
// consecutive frames (or taps) of eight channels. The row it slides along was zero-padded by
// pack.wgsl `frames`, so it reads one aligned vec4 per four steps with no bounds checks and shifts
// the window in registers; the eight weights (or output gradients) it multiplies were blocked by
// pack.wgsl `blocks` into two vec4s that every lane of the workgroup shares. Taps (and, for the
// weight gradient, frames) are padded with zeros to a multiple of four. Every sum runs in a fixed
// order.
//
// Kernels of at most 16 taps (the editor's folded decoder: 256 -> 146 channels, 13 taps) have
// faster kernels for the forward pass and the input gradient on devices with subgroups:
// conv1d_lanes.wgsl.

struct Params {
    batch: u32,
    c_in: u32,
    c_out: u32,
    frames: u32,
    width: u32,
    pad: u32,
    accumulate: u32, // backward_weight/backward_bias: 1 adds to the gradient instead of overwriting
    padded: u32,     // frames of the padded source rows: pad + frames + zeros, a multiple of 4
    taps: u32,       // width rounded up to a multiple of 4
    frames4: u32,    // frames rounded up to a multiple of 4
    _p0: u32,
    _p1: u32,
}

const WG: u32 = 64u;
const BLOCK: u32 = 8u; // channels per invocation

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;    // padded x (forward, backward_weight) or dy (backward_input)
@group(0) @binding(2) var<storage, read> packed: array<vec4<f32>>; // blocked weights, or blocked dy for backward_weight
@group(0) @binding(3) var<storage, read> bias: array<f32>;         // (c_out)
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;    // y (forward) or dx (backward_input)
@group(0) @binding(5) var<storage, read> grad_out: array<f32>;     // dy: (batch, c_out, frames), backward_bias
@group(0) @binding(6) var<storage, read_write> grad_weight: array<f32>; // (c_out, c_in, width)
@group(0) @binding(7) var<storage, read_write> grad_bias: array<f32>;   // (c_out)

// Eight channels' accumulators, each over four frames or taps.
struct Acc {
    a0: vec4<f32>,
    a1: vec4<f32>,
    a2: vec4<f32>,
    a3: vec4<f32>,
    a4: vec4<f32>,
    a5: vec4<f32>,
    a6: vec4<f32>,
    a7: vec4<f32>,
}

// acc[j] += m[j] * win for the eight multipliers m = (lo, hi) at packed[p], packed[p + 1].
fn mac(acc: Acc, win: vec4<f32>, p: u32) -> Acc {
    let lo = packed[p];
    let hi = packed[p + 1u];
    return Acc(
        acc.a0 + lo.x * win, acc.a1 + lo.y * win, acc.a2 + lo.z * win, acc.a3 + lo.w * win,
        acc.a4 + hi.x * win, acc.a5 + hi.y * win, acc.a6 + hi.z * win, acc.a7 + hi.w * win,
    );
}

// Four steps of the sliding window: a holds the current four values, b the next four; step j uses
// the window shifted by j. p is the packed index of step 0; steps are two vec4s apart.
fn mac4(acc: Acc, a: vec4<f32>, b: vec4<f32>, p: u32) -> Acc {
    var r = mac(acc, a, p);
    r = mac(r, vec4<f32>(a.yzw, b.x), p + 2u);
    r = mac(r, vec4<f32>(a.zw, b.xy), p + 4u);
    return mac(r, vec4<f32>(a.w, b.xyz), p + 6u);
}

// Slides the window along src from vec4 index `row` for `quads` groups of four steps, the
// multipliers starting at packed[p].
fn slide(acc: Acc, row: u32, p: u32, quads: u32) -> Acc {
    var r = acc;
    var a = src[row];
    for (var m = 0u; m < quads; m++) {
        let next = src[row + m + 1u];
        r = mac4(r, a, next, p + 8u * m);
        a = next;
    }
    return r;
}

fn zero() -> Acc {
    let z = vec4<f32>(0.0);
    return Acc(z, z, z, z, z, z, z, z);
}

fn columns(acc: Acc) -> array<vec4<f32>, 8> {
    return array<vec4<f32>, 8>(acc.a0, acc.a1, acc.a2, acc.a3, acc.a4, acc.a5, acc.a6, acc.a7);
}

// Correlates the padded src (c_src channels) with blocked weights into dst (c_dst channels) for one
// invocation's frames 4q..4q+3 and eight destination channels:
//   dst[n,d,t] = b[d] + sum_{s,k} packed[block][s][k][d - 8 block] * src[n,s,t+k]   (src padded)
// forward blocks w as is; backward_input blocks it transposed and time-reversed.
fn correlate(quad: u32, block: u32, n: u32, c_src: u32, c_dst: u32, b: array<f32, 8>) {
    let rows = params.padded / 4u;
    var acc = zero();
    for (var s = 0u; s < c_src; s++) {
        let row = (n * c_src + s) * rows + quad;
        acc = slide(acc, row, 2u * (block * c_src + s) * params.taps, params.taps / 4u);
    }
    let accs = columns(acc);
    let t0 = quad * 4u;
    for (var j = 0u; j < BLOCK; j++) {
        let d = block * BLOCK + j;
        if (d >= c_dst) {
            break;
        }
        let out_row = (n * c_dst + d) * params.frames;
        for (var f = 0u; f < 4u; f++) {
            if (t0 + f < params.frames) {
                dst[out_row + t0 + f] = accs[j][f] + b[j];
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

// grid: (c_in * tap quads / WG, c_out blocks, 1). Each invocation owns taps 4q..4q+3 of one input
// channel for eight output channels and sums over batch and frames in order; src is the padded x,
// packed the blocked dy (frames zero-padded to frames4).
@compute @workgroup_size(WG)
fn backward_weight(@builtin(global_invocation_id) id: vec3<u32>) {
    let quads = params.taps / 4u;
    if (id.x >= params.c_in * quads) {
        return;
    }
    let i = id.x / quads;
    let q = id.x % quads;
    let blocks = (params.c_out + BLOCK - 1u) / BLOCK;
    let rows = params.padded / 4u;
    var acc = zero();
    for (var n = 0u; n < params.batch; n++) {
        // The window of frame t and taps 4q..4q+3 is padded x[t + 4q ..]: vec4 index row + t/4.
        let row = (n * params.c_in + i) * rows + q;
        acc = slide(acc, row, 2u * (n * blocks + id.y) * params.frames4, params.frames4 / 4u);
    }
    let accs = columns(acc);
    for (var j = 0u; j < BLOCK; j++) {
        let o = id.y * BLOCK + j;
        if (o >= params.c_out) {
            break;
        }
        for (var f = 0u; f < 4u; f++) {
            let k = q * 4u + f;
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
