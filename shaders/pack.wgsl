// Layout changes for conv1d's register-blocked kernels (conv1d.wgsl).
//
// blocks: eight consecutive channels of one frame become two adjacent vec4s, so an invocation
// fetches the eight values it multiplies with two loads that every lane shares. x is viewed as
// (batch, channels, groups, frames); frames are zero-padded to `padded`.
//   mode 0:  out[n][cb][g][f][j] = x[n][8cb + j][g][f]
//   mode 1:  out[cb][n][g][f][j] = x[n][8cb + j][g][frames-1-f]      (transposed, time-reversed)
// A conv weight (c_out, c_in, width) is packed in mode 0 as (1, c_out, c_in, width) for the
// forward pass and in mode 1 as (c_out, c_in, 1, width) for the input gradient.
//
// frames: each (batch, channel) row is zero-padded by `pad` frames on the left and to `padded`
// frames in all, so the correlation reads aligned vec4s with no bounds checks:
//   mode 0:  out[n][c][f] = x[n][c][f - pad]              for 0 <= f - pad < frames, else 0
//   mode 1:  out[c][n][f] = x[n][c][frames - 1 - f]       for f < frames, else 0 (pad is 0)
// Mode 0 also lays a weight (c_out, c_in, width) out as rows of taps for conv1d's lanes kernels,
// and mode 1 transposes and time-reverses it for their input gradient.

struct Params {
    batch: u32,
    channels: u32,
    groups: u32,
    frames: u32,
    padded: u32, // frames after padding, a multiple of 4
    mode: u32,   // 0 as is; 1 transposed and reversed (blocks and frames alike)
    pad: u32,    // frames: left padding
    _p0: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<vec4<f32>>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

// x[n][c][g][f], zero past the last channel or frame.
fn at(n: u32, c: u32, g: u32, f: u32) -> f32 {
    let inside = c < params.channels && f < params.frames;
    let index = ((n * params.channels + min(c, params.channels - 1u)) * params.groups + g) * params.frames;
    let v = x[index + min(f, params.frames - 1u)];
    return select(0.0, v, inside);
}

// One invocation per (n, cb, g, f): eight values.
@compute @workgroup_size(WG)
fn blocks(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = flat(id, groups);
    let blocks = (params.channels + 7u) / 8u;
    if (index >= params.batch * blocks * params.groups * params.padded) {
        return;
    }
    let f = index % params.padded;
    let g = (index / params.padded) % params.groups;
    let cb = (index / (params.padded * params.groups)) % blocks;
    let n = index / (params.padded * params.groups * blocks);
    var source = f;
    var slot = index;
    if (params.mode == 1u) {
        // f counts taps from the end; taps past the real ones stay zero.
        source = select(params.frames, params.frames - 1u - f, f < params.frames);
        slot = ((cb * params.batch + n) * params.groups + g) * params.padded + f;
    }
    let c = cb * 8u;
    out[2u * slot] = vec4<f32>(at(n, c, g, source), at(n, c + 1u, g, source), at(n, c + 2u, g, source), at(n, c + 3u, g, source));
    out[2u * slot + 1u] = vec4<f32>(at(n, c + 4u, g, source), at(n, c + 5u, g, source), at(n, c + 6u, g, source), at(n, c + 7u, g, source));
}

// One invocation per output vec4.
@compute @workgroup_size(WG)
fn frames(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = flat(id, groups);
    let quads = params.padded / 4u;
    if (index >= params.batch * params.channels * quads) {
        return;
    }
    var row = index / quads;
    let reversed = params.mode == 1u;
    if (reversed) {
        // Output row (c, n) reads input row (n, c).
        row = (row % params.batch) * params.channels + row / params.batch;
    }
    let f0 = (index % quads) * 4u;
    var v = vec4<f32>(0.0);
    for (var j = 0u; j < 4u; j++) {
        let t = i32(f0 + j) - i32(params.pad);
        if (t >= 0 && t < i32(params.frames)) {
            let source = select(u32(t), params.frames - 1u - u32(t), reversed);
            v[j] = x[row * params.frames + source];
        }
    }
    out[index] = v;
}
