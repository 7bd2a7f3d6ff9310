//! `g[n,a,b] = s * sum_t h[n,a,t] h[n,b,t]`, `dh[n,a,t] = s * sum_b (dg[n,a,b] + dg[n,b,a]) h[n,b,t]`.

use crate::ops::gram::GramScale;

fn factor(scale: GramScale, frames: usize) -> f64 {
    match scale {
        GramScale::Sum => 1.0,
        GramScale::PerFrame => 1.0 / frames as f64,
    }
}

/// Returns g `(batch, channels, channels)`.
pub fn forward(
    scale: GramScale,
    batch: usize,
    channels: usize,
    frames: usize,
    h: &[f32], // (batch, channels, frames)
) -> Vec<f32> {
    let s = factor(scale, frames);
    let mut g = vec![0.0; batch * channels * channels];
    for n in 0..batch {
        for a in 0..channels {
            for b in 0..channels {
                let mut sum = 0.0;
                for t in 0..frames {
                    sum +=
                        f64::from(h[(n * channels + a) * frames + t]) * f64::from(h[(n * channels + b) * frames + t]);
                }
                g[(n * channels + a) * channels + b] = (s * sum) as f32;
            }
        }
    }
    g
}

/// Returns dh `(batch, channels, frames)`.
pub fn backward(
    scale: GramScale,
    batch: usize,
    channels: usize,
    frames: usize,
    h: &[f32],  // (batch, channels, frames)
    dg: &[f32], // (batch, channels, channels)
) -> Vec<f32> {
    let s = factor(scale, frames);
    let mut dh = vec![0.0; batch * channels * frames];
    for n in 0..batch {
        for a in 0..channels {
            for t in 0..frames {
                let mut sum = 0.0;
                for b in 0..channels {
                    let sym = f64::from(dg[(n * channels + a) * channels + b])
                        + f64::from(dg[(n * channels + b) * channels + a]);
                    sum += sym * f64::from(h[(n * channels + b) * frames + t]);
                }
                dh[(n * channels + a) * frames + t] = (s * sum) as f32;
            }
        }
    }
    dh
}
