// conv1d's forward pass and input gradient for kernels of at most 16 taps, on devices with
// subgroups of at least 8 invocations (see conv1d.wgsl for the sums, the padding and the Params).
//
// Lavapipe loads a storage buffer one lane at a time, so loads, not multiply-adds, set the speed.
// Here each invocation owns one destination channel and TILE consecutive frames, and a workgroup is
// eight invocations, one subgroup, sharing one frames tile. Per source row the subgroup needs the
// same twelve vec4s of the row (TILE frames and 16 taps past them): each invocation loads one or
// two and subgroupBroadcast hands them round, which on lavapipe is a register shuffle. Each
// invocation then loads its own four vec4s of taps and does 32 x 16 multiply-adds: about 21 per
// value it loads, where conv1d.wgsl's kernels do about 3.5.
//
// The weights come as rows of 16 taps zero-padded (pack.wgsl `frames`): (c_dst, c_src, 16),
// transposed and time-reversed for backward_input. Taps past the width add zeros, except that a
// width of 4q + 1 takes tap 12 alone for the last quad, which saves a width of 13 its three zero
// taps (1, 5 and 9 take the same path; their taps past the width are zero). Every invocation of a
// workgroup runs to the end, so that all eight take part in every broadcast; those past the last
// channel repeat its sums and store nothing. Sums run in a fixed order.
// grid: (ceil(c_dst / LANES), ceil(frames / TILE), batch)

struct Params {
    batch: u32,
    c_in: u32,
    c_out: u32,
    frames: u32,
    width: u32,
    pad: u32,
    accumulate: u32,
    padded: u32, // frames of the padded source rows: pad + frames + zeros, at least TILE tiles + 16
    taps: u32,
    frames4: u32,
    _p0: u32,
    _p1: u32,
}

const TILE: u32 = 32u;
const LANES: u32 = 8u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;    // padded x (forward) or dy (backward_input)
@group(0) @binding(2) var<storage, read> packed: array<vec4<f32>>; // rows of 16 taps per (dst, src) channel pair
@group(0) @binding(3) var<storage, read> bias: array<f32>;         // (c_out)
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;    // y (forward) or dx (backward_input)

// TILE frames of one channel's sums.
struct Sums {
    s0: vec4<f32>,
    s1: vec4<f32>,
    s2: vec4<f32>,
    s3: vec4<f32>,
    s4: vec4<f32>,
    s5: vec4<f32>,
    s6: vec4<f32>,
    s7: vec4<f32>,
}

// Source frames t0 .. t0 + 47 of one row, t0 the tile's first frame.
struct Window {
    x0: vec4<f32>,
    x1: vec4<f32>,
    x2: vec4<f32>,
    x3: vec4<f32>,
    x4: vec4<f32>,
    x5: vec4<f32>,
    x6: vec4<f32>,
    x7: vec4<f32>,
    x8: vec4<f32>,
    x9: vec4<f32>,
    x10: vec4<f32>,
    x11: vec4<f32>,
}

// Four taps w over frames a, then b: acc[f] += sum_j w[j] * window[f + j].
fn tap4(acc: vec4<f32>, w: vec4<f32>, a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return acc + w.x * a + w.y * vec4<f32>(a.yzw, b.x) + w.z * vec4<f32>(a.zw, b.xy) + w.w * vec4<f32>(a.w, b.xyz);
}

// Tap quad q (taps 4q .. 4q + 3, weights w) over the whole tile.
fn quad(acc: Sums, w: vec4<f32>, x: Window, q: u32) -> Sums {
    let v = array<vec4<f32>, 12>(x.x0, x.x1, x.x2, x.x3, x.x4, x.x5, x.x6, x.x7, x.x8, x.x9, x.x10, x.x11);
    return Sums(
        tap4(acc.s0, w, v[q], v[q + 1u]),
        tap4(acc.s1, w, v[q + 1u], v[q + 2u]),
        tap4(acc.s2, w, v[q + 2u], v[q + 3u]),
        tap4(acc.s3, w, v[q + 3u], v[q + 4u]),
        tap4(acc.s4, w, v[q + 4u], v[q + 5u]),
        tap4(acc.s5, w, v[q + 5u], v[q + 6u]),
        tap4(acc.s6, w, v[q + 6u], v[q + 7u]),
        tap4(acc.s7, w, v[q + 7u], v[q + 8u]),
    );
}

// The single tap 12 of a width-13 kernel.
fn tap12(acc: Sums, w: f32, x: Window) -> Sums {
    return Sums(
        acc.s0 + w * x.x3, acc.s1 + w * x.x4, acc.s2 + w * x.x5, acc.s3 + w * x.x6,
        acc.s4 + w * x.x7, acc.s5 + w * x.x8, acc.s6 + w * x.x9, acc.s7 + w * x.x10,
    );
}

// Row r's window: lane l loads vec4s l and 8 + min(l, 3), and the broadcasts share them.
fn window(r: u32, lane: u32) -> Window {
    let a = src[r + lane];
    let b = src[r + 8u + min(lane, 3u)];
    return Window(
        subgroupBroadcast(a, 0u), subgroupBroadcast(a, 1u), subgroupBroadcast(a, 2u), subgroupBroadcast(a, 3u),
        subgroupBroadcast(a, 4u), subgroupBroadcast(a, 5u), subgroupBroadcast(a, 6u), subgroupBroadcast(a, 7u),
        subgroupBroadcast(b, 0u), subgroupBroadcast(b, 1u), subgroupBroadcast(b, 2u), subgroupBroadcast(b, 3u),
    );
}

// Channel d's sums over the tile of item n. `single` is a constant at both call sites, so each loop
// body is straight-line code.
fn lanes(d: u32, tile: u32, n: u32, lane: u32, c_src: u32, single: bool) -> Sums {
    let z = vec4<f32>(0.0);
    var acc = Sums(z, z, z, z, z, z, z, z);
    let rows = params.padded / 4u;
    for (var s = 0u; s < c_src; s++) {
        let x = window((n * c_src + s) * rows + tile * (TILE / 4u), lane);
        let p = (d * c_src + s) * 4u;
        acc = quad(quad(quad(acc, packed[p], x, 0u), packed[p + 1u], x, 1u), packed[p + 2u], x, 2u);
        if (single) {
            acc = tap12(acc, packed[p + 3u].x, x);
        } else {
            acc = quad(acc, packed[p + 3u], x, 3u);
        }
    }
    return acc;
}

// The sums of the invocation's channel, or the last channel's past it.
fn sums(id: vec3<u32>, group: vec3<u32>, lane: u32, c_src: u32, c_dst: u32) -> Sums {
    let d = min(id.x, c_dst - 1u);
    if (params.width % 4u == 1u) {
        return lanes(d, group.y, group.z, lane, c_src, true);
    }
    return lanes(d, group.y, group.z, lane, c_src, false);
}

fn store(id: vec3<u32>, group: vec3<u32>, c_dst: u32, acc: Sums, b: f32) {
    if (id.x >= c_dst) {
        return;
    }
    let frames = array<vec4<f32>, 8>(acc.s0, acc.s1, acc.s2, acc.s3, acc.s4, acc.s5, acc.s6, acc.s7);
    let row = (group.z * c_dst + id.x) * params.frames;
    for (var f = 0u; f < TILE; f++) {
        let t = group.y * TILE + f;
        if (t < params.frames) {
            dst[row + t] = frames[f / 4u][f % 4u] + b;
        }
    }
}

@compute @workgroup_size(LANES)
fn forward_lanes(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let acc = sums(id, group, lane, params.c_in, params.c_out);
    store(id, group, params.c_out, acc, bias[min(id.x, params.c_out - 1u)]);
}

@compute @workgroup_size(LANES)
fn backward_input_lanes(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let acc = sums(id, group, lane, params.c_out, params.c_in);
    store(id, group, params.c_in, acc, 0.0);
}
