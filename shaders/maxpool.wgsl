// Max-pool x2 over frames, non-overlapping pairs (Holden 2016 §1.5; PyTorch MaxPool1d(2)):
//   y[n,c,j] = max(x[n,c,2j], x[n,c,2j+1]),  argmax[n,c,j] = 0 or 1 (the first on ties)
//   dx[n,c,2j+a] = dy[n,c,j] if a = argmax[n,c,j], else 0
// frames must be even; every row is contiguous, so pair j of the whole tensor is x[2j], x[2j+1].

struct Params {
    pairs: u32, // batch * channels * frames / 2
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read_write> argmax: array<u32>;
@group(0) @binding(4) var<storage, read> dy: array<f32>;
@group(0) @binding(5) var<storage, read> switches: array<u32>;
@group(0) @binding(6) var<storage, read_write> dx: array<f32>;

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = flat(id, groups);
    if (j >= params.pairs) {
        return;
    }
    let a = x[2u * j];
    let b = x[2u * j + 1u];
    let second = b > a;
    y[j] = select(a, b, second);
    argmax[j] = select(0u, 1u, second);
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = flat(id, groups);
    if (j >= params.pairs) {
        return;
    }
    let g = dy[j];
    let second = switches[j] == 1u;
    dx[2u * j] = select(g, 0.0, second);
    dx[2u * j + 1u] = select(0.0, g, second);
}
