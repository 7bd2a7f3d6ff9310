// Depool x2 over frames (Holden 2016 §1.5, Depool1DLayer; spec §1.13 item 2):
//   spread:  y[2j] = y[2j+1] = x[j] / 2              dx[j] = (dy[2j] + dy[2j+1]) / 2
//   random:  y[2j+s] = x[j], y[2j+1-s] = 0           dx[j] = dy[2j+s]
// with s = bit 0 of hash(j, seed): one slot of each pair keeps the value. The spread mode is the
// random mode's expectation, used for deterministic inference.

struct Params {
    pairs: u32, // batch * channels * input frames
    mode: u32,  // 0 spread, 1 random
    seed_lo: u32,
    seed_hi: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read> dy: array<f32>;
@group(0) @binding(4) var<storage, read_write> dx: array<f32>;

// Counter-based RNG, identical to manifold_core::rng::hash: a PCG output permutation applied to
// the counter mixed with each half of the seed.
fn permute(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn hash(counter: u32) -> u32 {
    return permute(permute(counter ^ params.seed_lo) + params.seed_hi);
}

fn flat(id: vec3<u32>, groups: vec3<u32>) -> u32 {
    return id.x + id.y * groups.x * WG;
}

@compute @workgroup_size(WG)
fn forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = flat(id, groups);
    if (j >= params.pairs) {
        return;
    }
    let v = x[j];
    if (params.mode == 0u) {
        y[2u * j] = 0.5 * v;
        y[2u * j + 1u] = 0.5 * v;
    } else {
        let second = (hash(j) & 1u) == 1u;
        y[2u * j] = select(v, 0.0, second);
        y[2u * j + 1u] = select(0.0, v, second);
    }
}

@compute @workgroup_size(WG)
fn backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let j = flat(id, groups);
    if (j >= params.pairs) {
        return;
    }
    if (params.mode == 0u) {
        dx[j] = 0.5 * (dy[2u * j] + dy[2u * j + 1u]);
    } else {
        dx[j] = dy[2u * j + (hash(j) & 1u)];
    }
}
