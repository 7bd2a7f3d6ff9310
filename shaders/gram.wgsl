// Gram matrix per batch item (Gatys et al. 2016; Holden 2016 style transfer, spec §1.11):
//   g[n,a,b]  = scale * sum_t h[n,a,t] * h[n,b,t]            scale = 1 (Holden) or 1/frames
//   dh[n,a,t] (+)= scale * sum_b (dg[n,a,b] + dg[n,b,a]) * h[n,b,t]     (overwrites unless accumulate)

struct Params {
    batch: u32,
    channels: u32,
    frames: u32,
    scale: f32,
    accumulate: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> h: array<f32>;
@group(0) @binding(2) var<storage, read_write> g: array<f32>;
@group(0) @binding(3) var<storage, read> dg: array<f32>;
@group(0) @binding(4) var<storage, read_write> dh: array<f32>;

// grid: (channels / WG, channels, batch); invocation (b, a, n) computes g[n,a,b].
@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = params.channels;
    let b = id.x;
    let a = id.y;
    let n = id.z;
    if (b >= c) {
        return;
    }
    let ra = (n * c + a) * params.frames;
    let rb = (n * c + b) * params.frames;
    var sum = 0.0;
    for (var t = 0u; t < params.frames; t++) {
        sum += h[ra + t] * h[rb + t];
    }
    g[(n * c + a) * c + b] = params.scale * sum;
}

// grid: (frames / WG, channels, batch); invocation (t, a, n) computes dh[n,a,t].
@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>) {
    let c = params.channels;
    let t = id.x;
    let a = id.y;
    let n = id.z;
    if (t >= params.frames) {
        return;
    }
    let gn = n * c * c;
    var sum = 0.0;
    for (var b = 0u; b < c; b++) {
        let sym = dg[gn + a * c + b] + dg[gn + b * c + a];
        sum += sym * h[(n * c + b) * params.frames + t];
    }
    let i = (n * c + a) * params.frames + t;
    dh[i] = params.scale * sum + select(0.0, dh[i], params.accumulate != 0u);
}
