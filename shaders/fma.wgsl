// FMA throughput: the device's own arithmetic ceiling, for the benchmarks.
// 24 independent chains a_j = a_j * m + k per iteration, m and k from the uniform so the compiler
// cannot fold them: flops = invocations * iterations * 24 * 2.

struct Params {
    iterations: u32,
    _p0: u32,
    m: f32,
    k: f32,
}

const WG: u32 = 64u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(WG)
fn peak(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = id.x + id.y * groups.x * WG;
    let s = f32(i) * 1e-6;
    var a = array<vec4<f32>, 6>(
        vec4<f32>(s, s + 1.0, s + 2.0, s + 3.0),
        vec4<f32>(s + 4.0, s + 5.0, s + 6.0, s + 7.0),
        vec4<f32>(s + 8.0, s + 9.0, s + 10.0, s + 11.0),
        vec4<f32>(s + 12.0, s + 13.0, s + 14.0, s + 15.0),
        vec4<f32>(s + 16.0, s + 17.0, s + 18.0, s + 19.0),
        vec4<f32>(s + 20.0, s + 21.0, s + 22.0, s + 23.0),
    );
    var a0 = a[0];
    var a1 = a[1];
    var a2 = a[2];
    var a3 = a[3];
    var a4 = a[4];
    var a5 = a[5];
    let m = params.m;
    let k = params.k;
    for (var it = 0u; it < params.iterations; it++) {
        a0 = fma(a0, vec4<f32>(m), vec4<f32>(k));
        a1 = fma(a1, vec4<f32>(m), vec4<f32>(k));
        a2 = fma(a2, vec4<f32>(m), vec4<f32>(k));
        a3 = fma(a3, vec4<f32>(m), vec4<f32>(k));
        a4 = fma(a4, vec4<f32>(m), vec4<f32>(k));
        a5 = fma(a5, vec4<f32>(m), vec4<f32>(k));
    }
    let total = a0 + a1 + a2 + a3 + a4 + a5;
    out[i] = total.x + total.y + total.z + total.w;
}
