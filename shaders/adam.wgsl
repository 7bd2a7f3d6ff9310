// Adam (Kingma & Ba 2015, Algorithm 1; Holden's nn/AdamTrainer.py, spec §1.7) over a whole flat
// parameter store in one dispatch:
//   m = b1*m + (1-b1)*g;  v = b2*v + (1-b2)*g^2
//   p -= lr * (m / c1) / (sqrt(v / c2) + eps),   c1 = 1 - b1^t, c2 = 1 - b2^t (t from 1)
// The host computes c1 and c2 in f64 for the step being taken.

struct Params {
    count: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    correction1: f32,
    correction2: f32,
    _p3: u32,
    _p4: u32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> param: array<f32>;
@group(0) @binding(2) var<storage, read> grad: array<f32>;
@group(0) @binding(3) var<storage, read_write> m: array<f32>;
@group(0) @binding(4) var<storage, read_write> v: array<f32>;

@compute @workgroup_size(WG)
fn step(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = id.x + id.y * groups.x * WG;
    if (i >= params.count) {
        return;
    }
    let g = grad[i];
    let m1 = params.beta1 * m[i] + (1.0 - params.beta1) * g;
    let v1 = params.beta2 * v[i] + (1.0 - params.beta2) * g * g;
    m[i] = m1;
    v[i] = v1;
    param[i] -= params.lr * (m1 / params.correction1) / (sqrt(v1 / params.correction2) + params.eps);
}
