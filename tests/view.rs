//! Pictures checked by their pixels: the PNG filmstrip of known synthetic clips, and the HTML page's
//! inlined data.

use glam::Vec3;
use manifold_motion::features::{self, Quirks};
use manifold_motion::synth::{self, Gait};
use manifold_view::png::{self, BACKGROUND, Filmstrip, GRID, PALETTE};
use manifold_view::{ViewClip, html};

fn walk(speed: f32, turn: f32, seconds: f32) -> ViewClip {
    let motion = synth::walk(Gait { seconds, ..Gait::walk(speed, turn) }).motion;
    let f = features::extract(&motion, Quirks::Corrected);
    ViewClip::from_features(&format!("walk {speed} {turn}"), &f.data, f.frame_time, f.placement)
}

fn near(a: [u8; 3], b: [u8; 3], tolerance: i32) -> bool {
    a.iter().zip(b).all(|(x, y)| (i32::from(*x) - i32::from(y)).abs() <= tolerance)
}

#[test]
fn the_filmstrip_draws_each_skeleton_where_its_joints_project() {
    let clips = [walk(10.0, 0.0, 3.0), walk(8.0, 0.5, 3.0)];
    let strip = Filmstrip { columns: 4, cell_width: 160, cell_height: 220 };
    let pixmap = png::render(&clips, strip).unwrap();
    assert_eq!((pixmap.width(), pixmap.height()), (640, 440));
    let pixel = |x: f32, y: f32| {
        let p = pixmap.pixel(x.round() as u32, y.round() as u32).expect("inside the image");
        [p.red(), p.green(), p.blue()]
    };
    for (row, clip) in clips.iter().enumerate() {
        for (column, frame) in png::frames_shown(clip, strip.columns).into_iter().enumerate() {
            let camera = png::camera(&clips, strip, row, column, frame);
            let joints: Vec<(f32, f32)> = clip.frame(frame).iter().map(|&p| camera.project(p)).collect();
            // The middle of every thigh, shin and spine bone is the clip's colour.
            for (a, b) in [(1, 2), (2, 3), (3, 4), (6, 7), (7, 8), (1, 10), (10, 11)] {
                let (pa, pb) = (joints[a], joints[b]);
                let mid = pixel(0.5 * (pa.0 + pb.0), 0.5 * (pa.1 + pb.1));
                assert!(near(mid, PALETTE[row], 40), "clip {row} frame {frame} bone {a}-{b}: {mid:?}");
            }
            // The head stays inside its own cell.
            let head = joints[13];
            let (w, h) = (strip.cell_width as f32, strip.cell_height as f32);
            assert!(head.0 > column as f32 * w && head.0 < (column + 1) as f32 * w, "head x {}", head.0);
            assert!(head.1 > row as f32 * h && head.1 < (row + 1) as f32 * h, "head y {}", head.1);
        }
    }
    // Not blank: background, grid and both clip colours are all there.
    let mut counts = [0usize; 4];
    for p in pixmap.pixels() {
        let rgb = [p.red(), p.green(), p.blue()];
        for (k, colour) in [BACKGROUND, GRID, PALETTE[0], PALETTE[1]].into_iter().enumerate() {
            counts[k] += usize::from(near(rgb, colour, 8));
        }
    }
    let total = (pixmap.width() * pixmap.height()) as usize;
    assert!(counts[0] > total / 2, "background {counts:?}");
    assert!(counts.iter().skip(1).all(|&c| c > 200), "grid and clip colours {counts:?}");
}

/// The JSON inlined in the page, parsed back.
fn inlined(page: &str) -> serde_json::Value {
    let start = page.find("const DATA = ").expect("the data slot is filled") + "const DATA = ".len();
    let end = start + page[start..].find(";\n").unwrap();
    serde_json::from_str(&page[start..end]).unwrap()
}

#[test]
fn the_page_is_self_contained_and_carries_every_frame() {
    let clips = [walk(10.0, 0.0, 4.0), walk(6.0, -0.4, 2.0)];
    let (page, every) = html::page(&clips, "test");
    assert_eq!(every, 1);
    for external in ["http://", "https://", "src=", "<link", "@import"] {
        assert!(!page.contains(external), "the page refers to `{external}`");
    }
    let data = inlined(&page);
    let decoded = data["clips"].as_array().unwrap();
    assert_eq!(decoded.len(), 2);
    for (clip, json) in clips.iter().zip(decoded) {
        assert_eq!(json["frames"].as_u64().unwrap() as usize, clip.frames());
        assert_eq!(json["joints"].as_u64().unwrap() as usize, clip.joints());
        // Positions survive the int16 quantisation to within one step.
        use base64::Engine;
        let pose = base64::engine::general_purpose::STANDARD.decode(json["pose"].as_str().unwrap()).unwrap();
        let track = base64::engine::general_purpose::STANDARD.decode(json["track"].as_str().unwrap()).unwrap();
        let step = json["step"].as_f64().unwrap() as f32;
        let f = clip.frames() / 2;
        let j = 13;
        let at = |bytes: &[u8], i: usize| i16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]) as f32 * step;
        let base = (f * clip.joints() + j) * 3;
        let gx = f32::from_le_bytes(track[8 * f..8 * f + 4].try_into().unwrap());
        let gz = f32::from_le_bytes(track[8 * f + 4..8 * f + 8].try_into().unwrap());
        let got = Vec3::new(at(&pose, base) + gx, at(&pose, base + 1), at(&pose, base + 2) + gz);
        assert!((got - clip.frame(f)[j]).length() < 2.0 * step, "{got} vs {}", clip.frame(f)[j]);
    }
}

#[test]
fn ten_minutes_fit_in_a_few_megabytes_and_longer_inputs_are_decimated() {
    let ten = walk(10.0, 0.2, 600.0);
    let (page, every) = html::page(std::slice::from_ref(&ten), "ten minutes");
    assert_eq!(every, 1);
    let mb = page.len() as f64 / 1e6;
    eprintln!("a 10-minute clip ({} frames at 60 fps) makes a {mb:.1} MB page", ten.frames());
    assert!(mb < 10.0, "{mb} MB");
    // Four of them (40 minutes) pass the budget and keep every second frame.
    let many = vec![ten.clone(), ten.clone(), ten.clone(), ten];
    let (page, every) = html::page(&many, "forty minutes");
    assert_eq!(every, 2);
    assert!(page.len() < 4 * 6_000_000, "{} bytes", page.len());
}

#[test]
fn loss_curves_are_drawn_with_both_series() {
    let dir = std::env::temp_dir().join(format!("manifold-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("loss.png");
    let train: Vec<f64> = (0..30).map(|e| 0.6 * (-0.12 * e as f64).exp() + 0.02).collect();
    let validation: Vec<f64> = (0..30).map(|e| 0.65 * (-0.1 * e as f64).exp() + 0.03).collect();
    let series = [
        manifold_view::plot::Series { name: "training", values: &train },
        manifold_view::plot::Series { name: "validation", values: &validation },
    ];
    let labels = manifold_view::plot::loss_curve(&path, "cae", &series).unwrap();
    eprintln!("labels: {labels:?}");
    let image = tiny_skia::Pixmap::load_png(&path).unwrap();
    assert_eq!((image.width(), image.height()), (900, 500));
    let count = |rgb: [u8; 3]| {
        image
            .pixels()
            .iter()
            .filter(|p| {
                [p.red(), p.green(), p.blue()].iter().zip(rgb).all(|(a, b)| (i32::from(*a) - i32::from(b)).abs() < 40)
            })
            .count()
    };
    assert!(count([220, 110, 20]) > 300 && count([40, 110, 210]) > 300, "both curves are drawn");
    assert!(
        manifold_view::plot::loss_curve(
            &path,
            "cae",
            &[manifold_view::plot::Series { name: "nan", values: &[f64::NAN] }]
        )
        .is_err()
    );
}
