// Ordered sum of partial sums into one loss slot: out[slot] = scale * sum_{p < count} partials[p].
// One invocation adds them in index order: no atomics, the same bits on every run.

struct Params {
    count: u32,
    slot: u32,
    scale: f32,
    _p0: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> partials: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(1)
fn sum() {
    var total = 0.0;
    for (var p = 0u; p < params.count; p++) {
        total += partials[p];
    }
    out[params.slot] = params.scale * total;
}
