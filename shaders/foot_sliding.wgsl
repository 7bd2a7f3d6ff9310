// Foot sliding (Holden 2016 §7; the original's synth/constraints.py foot_sliding, spec §1.10). For
// each foot j (heel and toe of each leg) with contact c[j, t] in {0, 1}, position p = (x, y, z) in
// the character's root frame, root velocity (vx, vz) and yaw velocity w:
//   e_x = x(t+1) - x(t) + vx(t) - w(t) z(t)      the rotational term -w (ŷ × p), x part
//   e_z = z(t+1) - z(t) + vz(t) + w(t) x(t)
//   e_y = y(t+1) - y(t)
//   loss = k_step * sum_{n, j, t < frames-1} c (e_x² + e_y² + e_z²) + k_floor * sum_{n, j, t} min(y(t), 0)²
// With k_step = 10 / (4 * batch * feet * (frames - 1)) and k_floor = 10 / (4 * batch * feet * frames)
// this is the original's mean of its four terms, each 10 * a mean. backward adds the gradient into dv.

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    chunk: u32, // frames (of all batch items, in order) per partial sum
    vx: u32,    // channel of the root's x velocity
    vz: u32,
    yaw: u32,
    _p0: u32,
    feet: vec4<u32>, // channel of each foot's x; y and z follow it
    k_step: f32,
    k_floor: f32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> v: array<f32>;
@group(0) @binding(2) var<storage, read> contacts: array<f32>; // (batch, 4, frames)
@group(0) @binding(3) var<storage, read_write> partials: array<f32>;
@group(0) @binding(4) var<storage, read_write> dv: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

fn at(n: u32, c: u32, t: u32) -> u32 {
    return (n * params.channels + c) * params.frames + t;
}

fn down(n: u32, j: u32, t: u32) -> f32 {
    return select(0.0, 1.0, contacts[(n * 4u + j) * params.frames + t] > 0.5);
}

// (e_x, e_y, e_z) of foot channel f at frame t < frames - 1.
fn slide(n: u32, f: u32, t: u32) -> vec3<f32> {
    let w = v[at(n, params.yaw, t)];
    let x = v[at(n, f, t)];
    let z = v[at(n, f + 2u, t)];
    return vec3<f32>(
        v[at(n, f, t + 1u)] - x + v[at(n, params.vx, t)] - w * z,
        v[at(n, f + 1u, t + 1u)] - v[at(n, f + 1u, t)],
        v[at(n, f + 2u, t + 1u)] - z + v[at(n, params.vz, t)] + w * x,
    );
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
        for (var j = 0u; j < 4u; j++) {
            let f = params.feet[j];
            if (t + 1u < params.frames) {
                let e = slide(n, f, t);
                sum += params.k_step * down(n, j, t) * dot(e, e);
            }
            let below = min(v[at(n, f + 1u, t)], 0.0);
            sum += params.k_floor * below * below;
        }
    }
    partials[p] = sum;
}

// One invocation per (n, t): the feet's channels and the root's at frame t, which only it writes.
@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat(id, groups);
    if (i >= params.batch * params.frames) {
        return;
    }
    let n = i / params.frames;
    let t = i % params.frames;
    let w = v[at(n, params.yaw, t)];
    var root = vec3<f32>(0.0); // d/d(vx, vz, w) at t
    for (var j = 0u; j < 4u; j++) {
        let f = params.feet[j];
        var g = vec3<f32>(0.0); // d/d(x, y, z) at t
        if (t + 1u < params.frames) {
            let e = 2.0 * params.k_step * down(n, j, t) * slide(n, f, t);
            g += vec3<f32>(-e.x + w * e.z, -e.y, -e.z - w * e.x);
            let x = v[at(n, f, t)];
            let z = v[at(n, f + 2u, t)];
            root += vec3<f32>(e.x, e.z, -z * e.x + x * e.z);
        }
        if (t > 0u) {
            g += 2.0 * params.k_step * down(n, j, t - 1u) * slide(n, f, t - 1u);
        }
        g.y += 2.0 * params.k_floor * min(v[at(n, f + 1u, t)], 0.0);
        dv[at(n, f, t)] += g.x;
        dv[at(n, f + 1u, t)] += g.y;
        dv[at(n, f + 2u, t)] += g.z;
    }
    dv[at(n, params.vx, t)] += root.x;
    dv[at(n, params.vz, t)] += root.y;
    dv[at(n, params.yaw, t)] += root.z;
}
