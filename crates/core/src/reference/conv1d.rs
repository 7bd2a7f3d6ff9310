//! Conv1d with zero "same" padding, cross-correlation: `y[n,o,t] = b[o] + sum_{i,k} w[o,i,k] x[n,i,t+k-pad]`.

use crate::ops::conv1d::Conv1d;

fn at(row: &[f32], t: isize) -> f64 {
    if t < 0 || t >= row.len() as isize { 0.0 } else { f64::from(row[t as usize]) }
}

/// Returns y `(batch, c_out, frames)`.
pub fn forward(
    layer: Conv1d,
    batch: usize,
    frames: usize,
    x: &[f32],      // (batch, c_in, frames)
    weight: &[f32], // (c_out, c_in, width)
    bias: &[f32],   // (c_out)
) -> Vec<f32> {
    let Conv1d { c_in, c_out, width } = layer;
    let pad = (width / 2) as isize;
    let mut y = vec![0.0; batch * c_out * frames];
    for n in 0..batch {
        for o in 0..c_out {
            for t in 0..frames {
                let mut sum = f64::from(bias[o]);
                for i in 0..c_in {
                    let row = &x[(n * c_in + i) * frames..][..frames];
                    for k in 0..width {
                        let w = f64::from(weight[(o * c_in + i) * width + k]);
                        sum += w * at(row, t as isize + k as isize - pad);
                    }
                }
                y[(n * c_out + o) * frames + t] = sum as f32;
            }
        }
    }
    y
}

/// Returns dx `(batch, c_in, frames)`: `dx[n,i,t] = sum_{o,k} w[o,i,k] dy[n,o,t-k+pad]`.
pub fn backward_input(
    layer: Conv1d,
    batch: usize,
    frames: usize,
    dy: &[f32],     // (batch, c_out, frames)
    weight: &[f32], // (c_out, c_in, width)
) -> Vec<f32> {
    let Conv1d { c_in, c_out, width } = layer;
    let pad = (width / 2) as isize;
    let mut dx = vec![0.0; batch * c_in * frames];
    for n in 0..batch {
        for i in 0..c_in {
            for t in 0..frames {
                let mut sum = 0.0;
                for o in 0..c_out {
                    let row = &dy[(n * c_out + o) * frames..][..frames];
                    for k in 0..width {
                        let w = f64::from(weight[(o * c_in + i) * width + k]);
                        sum += w * at(row, t as isize - k as isize + pad);
                    }
                }
                dx[(n * c_in + i) * frames + t] = sum as f32;
            }
        }
    }
    dx
}

/// Returns dw `(c_out, c_in, width)`: `dw[o,i,k] = sum_{n,t} dy[n,o,t] x[n,i,t+k-pad]`.
pub fn backward_weight(
    layer: Conv1d,
    batch: usize,
    frames: usize,
    x: &[f32],  // (batch, c_in, frames)
    dy: &[f32], // (batch, c_out, frames)
) -> Vec<f32> {
    let Conv1d { c_in, c_out, width } = layer;
    let pad = (width / 2) as isize;
    let mut dw = vec![0.0; c_out * c_in * width];
    for o in 0..c_out {
        for i in 0..c_in {
            for k in 0..width {
                let mut sum = 0.0;
                for n in 0..batch {
                    let row = &x[(n * c_in + i) * frames..][..frames];
                    for t in 0..frames {
                        let g = f64::from(dy[(n * c_out + o) * frames + t]);
                        sum += g * at(row, t as isize + k as isize - pad);
                    }
                }
                dw[(o * c_in + i) * width + k] = sum as f32;
            }
        }
    }
    dw
}

/// Returns db `(c_out)`: `db[o] = sum_{n,t} dy[n,o,t]`.
pub fn backward_bias(
    c_out: usize,
    batch: usize,
    frames: usize,
    dy: &[f32], // (batch, c_out, frames)
) -> Vec<f32> {
    let mut db = vec![0.0; c_out];
    for (o, out) in db.iter_mut().enumerate() {
        let mut sum = 0.0;
        for n in 0..batch {
            for t in 0..frames {
                sum += f64::from(dy[(n * c_out + o) * frames + t]);
            }
        }
        *out = sum as f32;
    }
    db
}
