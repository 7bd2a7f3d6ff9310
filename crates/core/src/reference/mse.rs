//! `loss = weight * mean((p - t)^2)`, `dp = weight * 2 (p - t) / count`.

pub fn forward(
    weight: f32,
    prediction: &[f32], // any shape
    target: &[f32],     // same shape
) -> f32 {
    let sum: f64 = prediction.iter().zip(target).map(|(&p, &t)| (f64::from(p) - f64::from(t)).powi(2)).sum();
    (f64::from(weight) * sum / prediction.len() as f64) as f32
}

pub fn backward(
    weight: f32,
    prediction: &[f32], // any shape
    target: &[f32],     // same shape
) -> Vec<f32> {
    let scale = f64::from(weight) / prediction.len() as f64;
    prediction.iter().zip(target).map(|(&p, &t)| (scale * 2.0 * (f64::from(p) - f64::from(t))) as f32).collect()
}
