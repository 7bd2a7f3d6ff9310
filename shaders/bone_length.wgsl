// Bone lengths (Holden 2016 §7; the original's joint_lengths, spec §1.10), with a small eps inside
// the root so a zero-length bone has a gradient (spec §6). Positions are read through a per-channel
// affine map, p = v * scale[c] + offset[c] (the identity for the editor's unnormalised motion, the
// dataset's std and mean for a network's normalised output):
//   L_b(n, t) = sqrt(|p_child - p_parent|² + eps)
//   loss = scale * sum_{n, b, t} (L_b(n, t) - target_b(n, t))²,   scale = weight / (batch * bones * frames)
// target_b is the bone's fixed length, or with `matching` the same bone's length in `reference`
// (mapped alike) at the same frame: a training target's own body, whatever it is.
// backward adds the gradient with respect to v into dv (none flows to the reference).

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    chunk: u32, // frames (of all batch items, in order) per partial sum
    bones: u32,
    matching: u32,
    stride: u32, // where the offsets start in `affine`
    _p0: u32,
    scale: f32,
    eps: f32,
    _p1: f32,
    _p2: f32,
}

// A bone: the x channels of its two joints (y and z follow) and its length.
struct Bone {
    child: u32,
    parent: u32,
    length: f32,
    _p0: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> v: array<f32>;
@group(0) @binding(2) var<storage, read> bones: array<Bone>;
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;
@group(0) @binding(4) var<storage, read_write> dv: array<f32>;
@group(0) @binding(5) var<storage, read> reference: array<f32>;
@group(0) @binding(6) var<storage, read> affine: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

fn base(n: u32, c: u32, t: u32) -> u32 {
    return (n * params.channels + c) * params.frames + t;
}

fn gain(c: u32) -> vec3<f32> {
    return vec3<f32>(affine[c], affine[c + 1u], affine[c + 2u]);
}

fn shift(c: u32) -> vec3<f32> {
    let o = params.stride + c;
    return vec3<f32>(affine[o], affine[o + 1u], affine[o + 2u]);
}

fn position(n: u32, c: u32, t: u32) -> vec3<f32> {
    let i = base(n, c, t);
    let f = params.frames;
    return vec3<f32>(v[i], v[i + f], v[i + 2u * f]) * gain(c) + shift(c);
}

fn reference_position(n: u32, c: u32, t: u32) -> vec3<f32> {
    let i = base(n, c, t);
    let f = params.frames;
    return vec3<f32>(reference[i], reference[i + f], reference[i + 2u * f]) * gain(c) + shift(c);
}

fn target_length(n: u32, b: u32, t: u32) -> f32 {
    if (params.matching == 0u) {
        return bones[b].length;
    }
    let d = reference_position(n, bones[b].child, t) - reference_position(n, bones[b].parent, t);
    return sqrt(dot(d, d) + params.eps);
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let p = flat(id, groups);
    let total = params.batch * params.frames;
    let start = p * params.chunk;
    if (start >= total) {
        return;
    }
    let end = min(start + params.chunk, total);
    var sum = 0.0;
    for (var i = start; i < end; i++) {
        let n = i / params.frames;
        let t = i % params.frames;
        for (var b = 0u; b < params.bones; b++) {
            let d = position(n, bones[b].child, t) - position(n, bones[b].parent, t);
            let e = sqrt(dot(d, d) + params.eps) - target_length(n, b, t);
            sum += params.scale * e * e;
        }
    }
    partials[p] = sum;
}

fn add(n: u32, c: u32, t: u32, g: vec3<f32>) {
    let i = base(n, c, t);
    let f = params.frames;
    let s = g * gain(c);
    dv[i] += s.x;
    dv[i + f] += s.y;
    dv[i + 2u * f] += s.z;
}

// One invocation per (n, t): every joint's channels at frame t, which only it writes, in bone order.
@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.frames) {
        return;
    }
    let n = i / params.frames;
    let t = i % params.frames;
    for (var b = 0u; b < params.bones; b++) {
        let d = position(n, bones[b].child, t) - position(n, bones[b].parent, t);
        let l = sqrt(dot(d, d) + params.eps);
        let g = (2.0 * params.scale * (l - target_length(n, b, t)) / l) * d;
        add(n, bones[b].child, t, g);
        add(n, bones[b].parent, t, -g);
    }
}
