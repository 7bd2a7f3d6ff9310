// Positional constraints (Holden 2016 §7.2, the original's demo_kicking / demo_punching end-effector
// costs): joint positions held at targets over frame ranges, each with its own weight.
//   root-local pin:  q = p_joint(t) - p_relative(t)       (p_relative = 0 without a relative joint)
//   world pin:       q = (cos θ x + sin θ z + tx,  y,  -sin θ x + cos θ z + tz)     θ, tx, tz from root_path.wgsl
//   loss = sum_{n, pins, first <= t <= last} weight * |q - target|²         (the host divides weight by the range's frames)
// backward adds the gradient into dv and writes d/d(θ, tx, tz) of every frame into dpath, for
// root_path.wgsl's backward to carry to the root velocities.

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    chunk: u32, // frames (of all batch items, in order) per partial sum
    pins: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

struct Pin {
    channel: u32,  // the joint's x channel; y and z follow
    relative: u32, // a joint's x channel, or NONE
    first: u32,
    last: u32,     // inclusive
    target_x: f32,
    target_y: f32,
    target_z: f32,
    weight: f32,
    world: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;
const NONE: u32 = 0xffffffffu;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> v: array<f32>;
@group(0) @binding(2) var<storage, read> pins: array<Pin>;
@group(0) @binding(3) var<storage, read> path: array<f32>; // (batch, 3, frames): θ, tx, tz
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;
@group(0) @binding(5) var<storage, read_write> dv: array<f32>;
@group(0) @binding(6) var<storage, read_write> dpath: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

fn at(n: u32, c: u32, t: u32) -> u32 {
    return (n * params.channels + c) * params.frames + t;
}

fn position(n: u32, c: u32, t: u32) -> vec3<f32> {
    return vec3<f32>(v[at(n, c, t)], v[at(n, c + 1u, t)], v[at(n, c + 2u, t)]);
}

fn path_at(n: u32, k: u32, t: u32) -> u32 {
    return (n * 3u + k) * params.frames + t;
}

fn covers(pin: Pin, t: u32) -> bool {
    return t >= pin.first && t <= pin.last;
}

// The pinned point of `pin` at frame t, in its space.
fn point(n: u32, pin: Pin, t: u32) -> vec3<f32> {
    let p = position(n, pin.channel, t);
    if (pin.world != 0u) {
        let a = path[path_at(n, 0u, t)];
        let c = cos(a);
        let s = sin(a);
        return vec3<f32>(c * p.x + s * p.z + path[path_at(n, 1u, t)], p.y, -s * p.x + c * p.z + path[path_at(n, 2u, t)]);
    }
    if (pin.relative != NONE) {
        return p - position(n, pin.relative, t);
    }
    return p;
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
        for (var k = 0u; k < params.pins; k++) {
            let pin = pins[k];
            if (covers(pin, t)) {
                let e = point(n, pin, t) - vec3<f32>(pin.target_x, pin.target_y, pin.target_z);
                sum += pin.weight * dot(e, e);
            }
        }
    }
    partials[p] = sum;
}

fn add(n: u32, c: u32, t: u32, g: vec3<f32>) {
    dv[at(n, c, t)] += g.x;
    dv[at(n, c + 1u, t)] += g.y;
    dv[at(n, c + 2u, t)] += g.z;
}

// One invocation per (n, t): the channels and the path at frame t, which only it writes, in pin order.
@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.frames) {
        return;
    }
    let n = i / params.frames;
    let t = i % params.frames;
    var root = vec3<f32>(0.0); // d/d(θ, tx, tz)
    for (var k = 0u; k < params.pins; k++) {
        let pin = pins[k];
        if (!covers(pin, t)) {
            continue;
        }
        let e = 2.0 * pin.weight * (point(n, pin, t) - vec3<f32>(pin.target_x, pin.target_y, pin.target_z));
        if (pin.world != 0u) {
            let p = position(n, pin.channel, t);
            let a = path[path_at(n, 0u, t)];
            let c = cos(a);
            let s = sin(a);
            add(n, pin.channel, t, vec3<f32>(c * e.x - s * e.z, e.y, s * e.x + c * e.z));
            root += vec3<f32>(e.x * (-s * p.x + c * p.z) + e.z * (-c * p.x - s * p.z), e.x, e.z);
        } else {
            add(n, pin.channel, t, e);
            if (pin.relative != NONE) {
                add(n, pin.relative, t, -e);
            }
        }
    }
    dpath[path_at(n, 0u, t)] = root.x;
    dpath[path_at(n, 1u, t)] = root.y;
    dpath[path_at(n, 2u, t)] = root.z;
}
