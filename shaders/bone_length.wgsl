// Bone lengths (Holden 2016 §7; the original's joint_lengths, spec §1.10), with a small eps inside
// the root so a zero-length bone has a gradient (spec §6):
//   L_b(t) = sqrt(|p_child - p_parent|² + eps)
//   loss = scale * sum_{n, b, t} (L_b(t) - length_b)²,   scale = weight / (batch * bones * frames)
// backward adds the gradient into dv.

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    chunk: u32, // frames (of all batch items, in order) per partial sum
    bones: u32,
    _p0: u32,
    scale: f32,
    eps: f32,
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

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

fn position(n: u32, c: u32, t: u32) -> vec3<f32> {
    let base = (n * params.channels + c) * params.frames + t;
    return vec3<f32>(v[base], v[base + params.frames], v[base + 2u * params.frames]);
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
            let e = sqrt(dot(d, d) + params.eps) - bones[b].length;
            sum += params.scale * e * e;
        }
    }
    partials[p] = sum;
}

fn add(n: u32, c: u32, t: u32, g: vec3<f32>) {
    let base = (n * params.channels + c) * params.frames + t;
    dv[base] += g.x;
    dv[base + params.frames] += g.y;
    dv[base + 2u * params.frames] += g.z;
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
        let g = (2.0 * params.scale * (l - bones[b].length) / l) * d;
        add(n, bones[b].child, t, g);
        add(n, bones[b].parent, t, -g);
    }
}
