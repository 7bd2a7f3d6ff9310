//! Max-pool x2 over frames: `y[j] = max(x[2j], x[2j+1])`, argmax the first on ties.

/// Returns (y, argmax), both `(batch, channels, frames/2)`.
pub fn forward(x: &[f32], // (batch, channels, frames), frames even
) -> (Vec<f32>, Vec<u32>) {
    let mut y = Vec::with_capacity(x.len() / 2);
    let mut argmax = Vec::with_capacity(x.len() / 2);
    for pair in x.chunks_exact(2) {
        if pair[1] > pair[0] {
            y.push(pair[1]);
            argmax.push(1);
        } else {
            y.push(pair[0]);
            argmax.push(0);
        }
    }
    (y, argmax)
}

/// Returns dx `(batch, channels, frames)`.
pub fn backward(
    dy: &[f32],     // (batch, channels, frames/2)
    argmax: &[u32], // (batch, channels, frames/2)
) -> Vec<f32> {
    let mut dx = vec![0.0; dy.len() * 2];
    for j in 0..dy.len() {
        dx[2 * j + argmax[j] as usize] = dy[j];
    }
    dx
}
