// The epilogue of a decoder whose spread depool is folded into its convolution (the editor's
// decoder, crates/editor): the convolution runs at the hidden units' half rate and writes two phase
// planes, the even and the odd output frames; this interleaves them and maps them out of
// normalised space (spec §1.10: V(H) = dec(H) * Xstd + Xmean):
//   v[n, c, 2s + p] = y[n, p * channels + c, s] * scale[c] + offset[c]        p in {0, 1}
//   dy[n, p * channels + c, s] = dv[n, c, 2s + p] * scale[c]

struct Params {
    batch: u32,
    channels: u32, // of v
    frames: u32,   // of v; even
    _p0: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> y: array<f32>;
@group(0) @binding(2) var<storage, read> scale: array<f32>;
@group(0) @binding(3) var<storage, read> offset: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;
@group(0) @binding(5) var<storage, read> dv: array<f32>;
@group(0) @binding(6) var<storage, read_write> dy: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

// Index i of v to its element of y.
fn phase_index(i: u32) -> u32 {
    let t = i % params.frames;
    let c = (i / params.frames) % params.channels;
    let n = i / (params.frames * params.channels);
    let half = params.frames / 2u;
    return ((n * 2u + t % 2u) * params.channels + c) * half + t / 2u;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.channels * params.frames) {
        return;
    }
    let c = (i / params.frames) % params.channels;
    v[i] = y[phase_index(i)] * scale[c] + offset[c];
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.channels * params.frames) {
        return;
    }
    let c = (i / params.frames) % params.channels;
    dy[phase_index(i)] = dv[i] * scale[c];
}
