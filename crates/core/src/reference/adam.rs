//! Adam (Kingma & Ba 2015, Algorithm 1), step `t` from 1, bias correction with that `t`.

use crate::ops::adam::Adam;

/// Updates `param`, `m` and `v` in place.
pub fn step(
    adam: Adam,
    t: u64,
    param: &mut [f32], // (count)
    grad: &[f32],      // (count)
    m: &mut [f32],     // (count)
    v: &mut [f32],     // (count)
) {
    let t = t.max(1) as i32;
    let c1 = 1.0 - f64::from(adam.beta1).powi(t);
    let c2 = 1.0 - f64::from(adam.beta2).powi(t);
    for i in 0..param.len() {
        let g = f64::from(grad[i]);
        let m1 = f64::from(adam.beta1) * f64::from(m[i]) + (1.0 - f64::from(adam.beta1)) * g;
        let v1 = f64::from(adam.beta2) * f64::from(v[i]) + (1.0 - f64::from(adam.beta2)) * g * g;
        m[i] = m1 as f32;
        v[i] = v1 as f32;
        let update = f64::from(adam.lr) * (m1 / c1) / ((v1 / c2).sqrt() + f64::from(adam.eps));
        param[i] = (f64::from(param[i]) - update) as f32;
    }
}
