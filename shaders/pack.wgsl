// Channel blocking for conv1d's register-blocked kernels: eight consecutive channels of one frame
// become two adjacent vec4s, so an invocation fetches the eight values it multiplies with two loads
// that every lane of the workgroup shares.
//   mode 0 (activations, weights):  out[n][cb][t][j] = x[n][cb*8 + j][t]
//   mode 1 (weights for backward_input, transposed and time-reversed):
//                                   out[cb][n][frames-1-t][j] = x[n][cb*8 + j][t]
// with x viewed as (batch, channels, frames) and zeros for channels past the end. A conv weight
// (c_out, c_in, width) is packed in mode 0 as (1, c_out, c_in*width) and in mode 1 as
// (c_out, c_in, width).

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    mode: u32, // 0 blocked, 1 transposed and reversed
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<vec4<f32>>;

fn at(n: u32, c: u32, t: u32) -> f32 {
    let v = x[(n * params.channels + min(c, params.channels - 1u)) * params.frames + t];
    return select(0.0, v, c < params.channels);
}

// One invocation per (n, cb, t).
@compute @workgroup_size(WG)
fn blocks(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = id.x + id.y * groups.x * WG;
    let blocks = (params.channels + 7u) / 8u;
    if (index >= params.batch * blocks * params.frames) {
        return;
    }
    let t = index % params.frames;
    let cb = (index / params.frames) % blocks;
    let n = index / (params.frames * blocks);
    let c = cb * 8u;
    let lo = vec4<f32>(at(n, c, t), at(n, c + 1u, t), at(n, c + 2u, t), at(n, c + 3u, t));
    let hi = vec4<f32>(at(n, c + 4u, t), at(n, c + 5u, t), at(n, c + 6u, t), at(n, c + 7u, t));
    var slot = index;
    if (params.mode == 1u) {
        slot = (cb * params.batch + n) * params.frames + (params.frames - 1u - t);
    }
    out[2u * slot] = lo;
    out[2u * slot + 1u] = hi;
}
