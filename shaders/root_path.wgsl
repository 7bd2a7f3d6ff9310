// The root's path in world space from its per-frame velocities, as the original integrates them
// (nn/AnimationPlot.py; spec §1.3 "Back to world space"): heading θ and translation (tx, tz) of frame t,
//   θ(t)  = -sum_{s < t} w(s)
//   tr(t) = sum_{s < t} Ry(θ(s+1)) (vx(s), vz(s)),      Ry(a) (x, z) = (cos a x + sin a z, -sin a x + cos a z)
// and the way back: given g = d/d(θ, tx, tz) per frame, with S(u) = sum_{t >= u} g_tr(t),
//   d/d(vx, vz)(s) = Ry(θ(s+1))ᵀ S(s+1)
//   d/dw(s) = -sum_{t >= s} G(t),   G(t) = g_θ(t+1) + (dRy/da(θ(t+1)) (vx(t), vz(t))) · S(t+1)
// Both are chunked scans: one workgroup per batch item, each invocation one run of frames, the
// run totals scanned in order by one invocation. No atomics; the same bits on every run.

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    vx: u32, // channel of the root's x velocity
    vz: u32,
    yaw: u32,
    _p0: u32,
    _p1: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> v: array<f32>;
@group(0) @binding(2) var<storage, read_write> path: array<f32>; // (batch, 3, frames)
@group(0) @binding(3) var<storage, read> path_in: array<f32>;
@group(0) @binding(4) var<storage, read> dpath: array<f32>;
@group(0) @binding(5) var<storage, read_write> dv: array<f32>;

var<workgroup> totals: array<vec2<f32>, WG>;

fn at(n: u32, c: u32, t: u32) -> u32 {
    return (n * params.channels + c) * params.frames + t;
}

fn path_at(n: u32, k: u32, t: u32) -> u32 {
    return (n * 3u + k) * params.frames + t;
}

fn rotate(a: f32, p: vec2<f32>) -> vec2<f32> {
    let c = cos(a);
    let s = sin(a);
    return vec2<f32>(c * p.x + s * p.y, -s * p.x + c * p.y);
}

fn velocity(n: u32, t: u32) -> vec2<f32> {
    return vec2<f32>(v[at(n, params.vx, t)], v[at(n, params.vz, t)]);
}

// Replaces totals[k] by the sum of the runs before k (after: from k + 1), in order, on one invocation.
fn scan(lane: u32, after: bool) {
    workgroupBarrier();
    if (lane == 0u) {
        var run = vec2<f32>(0.0);
        for (var k = 0u; k < WG; k++) {
            let j = select(k, WG - 1u - k, after);
            let here = totals[j];
            totals[j] = run;
            run += here;
        }
    }
    workgroupBarrier();
}

@compute @workgroup_size(WG)
fn forward(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let n = wid.x;
    let lane = lid.x;
    let per = (params.frames + WG - 1u) / WG;
    let start = min(lane * per, params.frames);
    let end = min(start + per, params.frames);
    // Heading: exclusive prefix of -w.
    var local = 0.0;
    for (var t = start; t < end; t++) {
        local -= v[at(n, params.yaw, t)];
    }
    totals[lane] = vec2<f32>(local, 0.0);
    scan(lane, false);
    var heading = totals[lane].x;
    for (var t = start; t < end; t++) {
        path[path_at(n, 0u, t)] = heading;
        heading -= v[at(n, params.yaw, t)];
    }
    // Translation: exclusive prefix of the velocities turned by the next frame's heading.
    var moved = vec2<f32>(0.0);
    for (var t = start; t < end; t++) {
        let next = path[path_at(n, 0u, t)] - v[at(n, params.yaw, t)];
        moved += rotate(next, velocity(n, t));
    }
    totals[lane] = moved;
    scan(lane, false);
    var tr = totals[lane];
    for (var t = start; t < end; t++) {
        path[path_at(n, 1u, t)] = tr.x;
        path[path_at(n, 2u, t)] = tr.y;
        let next = path[path_at(n, 0u, t)] - v[at(n, params.yaw, t)];
        tr += rotate(next, velocity(n, t));
    }
}

fn g_tr(n: u32, t: u32) -> vec2<f32> {
    return vec2<f32>(dpath[path_at(n, 1u, t)], dpath[path_at(n, 2u, t)]);
}

// G(t) of the comment above, given S(t+1).
fn turn_gradient(n: u32, t: u32, s_next: vec2<f32>) -> f32 {
    if (t + 1u >= params.frames) {
        return 0.0;
    }
    let a = path_in[path_at(n, 0u, t + 1u)];
    let p = velocity(n, t);
    let c = cos(a);
    let s = sin(a);
    let d = vec2<f32>(-s * p.x + c * p.y, -c * p.x - s * p.y);
    return dpath[path_at(n, 0u, t + 1u)] + dot(d, s_next);
}

@compute @workgroup_size(WG)
fn backward(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let n = wid.x;
    let lane = lid.x;
    let per = (params.frames + WG - 1u) / WG;
    let start = min(lane * per, params.frames);
    let end = min(start + per, params.frames);
    // S over the runs after this one.
    var local = vec2<f32>(0.0);
    for (var t = start; t < end; t++) {
        local += g_tr(n, t);
    }
    totals[lane] = local;
    scan(lane, true);
    let s_after = totals[lane];
    // Walk back: S(t+1) is known at t; sum G over the run for the heading's scan.
    var s_next = s_after;
    var turned = 0.0;
    for (var k = end; k > start; k--) {
        let t = k - 1u;
        turned += turn_gradient(n, t, s_next);
        s_next += g_tr(n, t);
    }
    totals[lane] = vec2<f32>(turned, 0.0);
    scan(lane, true);
    var g_after = totals[lane].x;
    s_next = s_after;
    for (var k = end; k > start; k--) {
        let t = k - 1u;
        let a = path_in[path_at(n, 0u, t)] - v[at(n, params.yaw, t)];
        let c = cos(a);
        let s = sin(a);
        dv[at(n, params.vx, t)] += c * s_next.x - s * s_next.y;
        dv[at(n, params.vz, t)] += s * s_next.x + c * s_next.y;
        g_after += turn_gradient(n, t, s_next);
        dv[at(n, params.yaw, t)] -= g_after;
        s_next += g_tr(n, t);
    }
}
