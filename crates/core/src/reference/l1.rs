//! `loss = scale * sum|x|`, `grad += scale * sign(x)` with sign(0) = 0.

pub fn forward(
    scale: f32,
    x: &[f32], // any shape
) -> f32 {
    let sum: f64 = x.iter().map(|&v| f64::from(v).abs()).sum();
    (f64::from(scale) * sum) as f32
}

/// Adds the penalty's gradient to `grad`.
pub fn backward(
    scale: f32,
    x: &[f32],        // any shape
    grad: &mut [f32], // same shape, accumulated into
) {
    for (g, &v) in grad.iter_mut().zip(x) {
        let sign = if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            0.0
        };
        *g += scale * sign;
    }
}
