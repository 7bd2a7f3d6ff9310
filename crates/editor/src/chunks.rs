//! Clips longer than one pass: overlapping chunks, each edited on its own, blended across the seams.
//!
//! The networks are fully convolutional, so any clip the device's buffers hold goes through in one
//! pass. Past that, the clip is cut into chunks of at most `max` frames that overlap by `overlap`;
//! in each overlap the two chunks' results are cross-faded linearly, so the seam is a weighted mean of
//! two estimates of the same frames rather than a cut.

use std::ops::Range;

use crate::error::{Error, Result};

/// The chunks covering `frames` frames: at most `max` long (even), each overlapping the next by
/// `overlap`, the last ending at the clip's end. One chunk when the clip fits.
pub fn plan(frames: usize, max: usize, overlap: usize) -> Result<Vec<Range<usize>>> {
    let max = max & !1;
    if max == 0 || overlap * 2 > max {
        return Err(Error::Input {
            what: "chunks".into(),
            problem: format!(
                "{max} frames a chunk cannot overlap by {overlap}; use chunks of at least {}",
                2 * overlap + 2
            ),
        });
    }
    if frames <= max {
        return Ok(std::iter::once(0..frames).collect());
    }
    let stride = max - overlap;
    let mut out = Vec::new();
    let mut start = 0;
    loop {
        if start + max >= frames {
            out.push(frames.saturating_sub(max)..frames);
            break;
        }
        out.push(start..start + max);
        start += stride;
    }
    Ok(out)
}

/// Blends each chunk's result (frame-major `(chunk frames, channels)`, in `chunks` order) into one
/// clip of `frames` frames: linear cross-fades over the overlaps, each chunk alone elsewhere.
pub fn blend(frames: usize, channels: usize, chunks: &[Range<usize>], results: &[Vec<f32>]) -> Result<Vec<f32>> {
    if results.len() != chunks.len() {
        return Err(Error::Input {
            what: "chunks".into(),
            problem: format!("{} results for {} chunks", results.len(), chunks.len()),
        });
    }
    let mut sum = vec![0.0f64; frames * channels];
    let mut weight = vec![0.0f64; frames];
    for (k, (chunk, data)) in chunks.iter().zip(results).enumerate() {
        if data.len() != chunk.len() * channels {
            return Err(Error::Input {
                what: "chunk".into(),
                problem: format!("{} values for {} frames of {channels} channels", data.len(), chunk.len()),
            });
        }
        // Ramps over the overlaps with the neighbours, flat elsewhere.
        let before = if k > 0 { chunks[k - 1].end.saturating_sub(chunk.start) } else { 0 };
        let after = if k + 1 < chunks.len() { chunk.end.saturating_sub(chunks[k + 1].start) } else { 0 };
        for (i, t) in chunk.clone().enumerate() {
            let mut w = 1.0f64;
            if i < before {
                w = w.min((i as f64 + 0.5) / before as f64);
            }
            let from_end = chunk.len() - 1 - i;
            if from_end < after {
                w = w.min((from_end as f64 + 0.5) / after as f64);
            }
            weight[t] += w;
            for c in 0..channels {
                sum[t * channels + c] += w * f64::from(data[i * channels + c]);
            }
        }
    }
    Ok(sum.iter().enumerate().map(|(i, s)| (s / weight[i / channels].max(1e-12)) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_clip_with_the_overlap() {
        assert_eq!(plan(100, 240, 60).unwrap(), vec![0..100]);
        let p = plan(1000, 240, 60).unwrap();
        assert_eq!(p.first().unwrap().start, 0);
        assert_eq!(p.last().unwrap().end, 1000);
        for w in p.windows(2) {
            assert!(w[0].end >= w[1].start + 60, "{w:?}");
            assert!(w[1].len() <= 240);
        }
        assert!(plan(1000, 100, 60).is_err());
    }

    #[test]
    fn blending_equal_chunks_gives_them_back() {
        let frames = 700;
        let data: Vec<f32> = (0..frames * 3).map(|i| (i as f32 * 0.37).sin()).collect();
        let p = plan(frames, 200, 50).unwrap();
        let results: Vec<Vec<f32>> = p.iter().map(|r| data[r.start * 3..r.end * 3].to_vec()).collect();
        let out = blend(frames, 3, &p, &results).unwrap();
        for (a, b) in out.iter().zip(&data) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
