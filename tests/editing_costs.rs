//! The editor's cost kernels (channel MSE, interleave, foot sliding, bone lengths, pins, the root's
//! path): each CPU reference against central finite differences, then the GPU against the reference,
//! at awkward shapes.

mod common;

use common::{assert_close, assert_gradient, dot, gpu, seeded};
use manifold_core::ops::bone_length::{self, Bone, Bones};
use manifold_core::ops::foot_sliding::{self, Feet};
use manifold_core::ops::pin::{self, Pin, Pins, Space};
use manifold_core::ops::reduce::Losses;
use manifold_core::ops::root_path::{self, Root};
use manifold_core::ops::{channel_mse, interleave};
use manifold_core::reference;
use manifold_core::{Shape, Tensor};

const SHAPE: Shape = Shape::new(2, 17, 37);
const ROOT: Root = Root { vx: 14, vz: 15, yaw: 16 };
const FEET: Feet = Feet { feet: [0, 3, 7, 10], root: ROOT };

fn motion(seed: u64) -> Vec<f32> {
    // Yaw velocities small, as real ones are, so the path turns a few radians at most.
    let mut v = seeded(SHAPE.len(), seed);
    for n in 0..SHAPE.batch {
        for t in 0..SHAPE.frames {
            v[(n * SHAPE.channels + ROOT.yaw) * SHAPE.frames + t] *= 0.2;
        }
    }
    v
}

fn contacts() -> Vec<f32> {
    seeded(SHAPE.with_channels(4).len(), 7).iter().map(|&x| if x > 0.0 { 1.0 } else { 0.0 }).collect()
}

fn bones() -> Vec<Bone> {
    vec![
        Bone { child: 3, parent: 0, length: 0.7 },
        Bone { child: 7, parent: 3, length: 1.1 },
        Bone { child: 10, parent: 3, length: 0.4 },
        Bone { child: 0, parent: 10, length: 0.9 },
    ]
}

fn pins() -> Vec<Pin> {
    vec![
        Pin {
            channel: 3,
            space: Space::Local { relative: None },
            first: 2,
            last: 9,
            target: [0.3, -0.2, 0.5],
            weight: 1.5,
        },
        Pin {
            channel: 7,
            space: Space::Local { relative: Some(0) },
            first: 20,
            last: 36,
            target: [0.1, 0.2, -0.4],
            weight: 0.7,
        },
        Pin { channel: 10, space: Space::World, first: 5, last: 30, target: [1.0, 0.5, 2.0], weight: 2.0 },
        Pin { channel: 0, space: Space::World, first: 36, last: 36, target: [-1.0, 0.0, 0.5], weight: 1.0 },
    ]
}

#[test]
fn references_match_finite_differences() {
    let v = motion(1);
    let range = 4..9;
    let target = seeded(SHAPE.with_channels(range.len()).len(), 2);
    let dx = reference::channel_mse::backward(SHAPE, &v, range.clone(), &target, 10.0);
    let f = |x: &[f32]| f64::from(reference::channel_mse::forward(SHAPE, x, range.clone(), &target, 10.0));
    assert_gradient("channel_mse", f, &v, &dx, 300);

    let c = contacts();
    let dv = reference::foot_sliding::backward(FEET, SHAPE, &v, &c, 3.0);
    let f = |x: &[f32]| f64::from(reference::foot_sliding::forward(FEET, SHAPE, x, &c, 3.0));
    assert_gradient("foot_sliding", f, &v, &dv, 400);

    let b = bones();
    let dv = reference::bone_length::backward(&b, SHAPE, &v, 2.0);
    let f = |x: &[f32]| f64::from(reference::bone_length::forward(&b, SHAPE, x, 2.0));
    assert_gradient("bone_length", f, &v, &dv, 400);

    // Pins, world pins through the root's path: the composed gradient.
    let p = pins();
    let composed = |x: &[f32]| {
        let path = reference::root_path::forward(ROOT, SHAPE, x);
        f64::from(reference::pin::forward(&p, SHAPE, x, &path))
    };
    let path = reference::root_path::forward(ROOT, SHAPE, &v);
    let (mut dv, dpath) = reference::pin::backward(&p, SHAPE, &v, &path);
    let through = reference::root_path::backward(ROOT, SHAPE, &v, &dpath);
    dv.iter_mut().zip(&through).for_each(|(a, b)| *a += b);
    assert_gradient("pin through root_path", composed, &v, &dv, 629);

    // The interleave is linear: its backward is its transpose.
    let vs = Shape::new(3, 5, 38);
    let y = seeded(vs.len(), 3);
    let r = seeded(vs.len(), 4);
    let (scale, offset) = (seeded(5, 5), seeded(5, 6));
    let dy = reference::interleave::backward(vs, &r, &scale);
    let f = |y: &[f32]| dot(&reference::interleave::forward(vs, y, &scale, &offset), &r);
    assert_gradient("interleave", f, &y, &dy, 200);
}

#[test]
fn root_path_integrates_as_the_features_do() {
    // A constant turn and speed: the path is a circle through the origin.
    let shape = Shape::new(1, 3, 200);
    let root = Root { vx: 0, vz: 1, yaw: 2 };
    let (speed, turn) = (0.5f32, 0.02f32);
    let mut v = vec![0.0; shape.len()];
    for t in 0..200 {
        v[200 + t] = speed;
        v[400 + t] = turn;
    }
    let path = reference::root_path::forward(root, shape, &v);
    let step = |t: usize| (path[200 + t + 1] - path[200 + t], path[400 + t + 1] - path[400 + t]);
    for (t, heading) in path[..198].iter().enumerate() {
        assert!((heading + turn * t as f32).abs() < 1e-4, "frame {t}: heading {heading}");
        // Each step is the speed long, and the next one turns by the yaw velocity.
        let ((x0, z0), (x1, z1)) = (step(t), step(t + 1));
        assert!(((x0 * x0 + z0 * z0).sqrt() - speed).abs() < 1e-4, "frame {t}: step ({x0}, {z0})");
        let angle = (x0 * z1 - z0 * x1).atan2(x0 * x1 + z0 * z1);
        assert!((angle - turn).abs() < 1e-3, "frame {t}: turned {angle}, not {turn}");
    }
}

fn upload(data: &[f32], shape: Shape) -> Tensor {
    Tensor::from_slice(gpu(), shape, data).unwrap()
}

#[test]
fn gpu_matches_reference_costs() {
    let gpu = gpu();
    let v = motion(11);
    let vt = upload(&v, SHAPE);
    let losses = Losses::new(gpu, 5).unwrap();
    let dv = Tensor::zeros(gpu, SHAPE).unwrap();
    let mut d = Vec::new();

    let range = 14..17;
    let target = seeded(SHAPE.with_channels(3).len(), 12);
    let tt = upload(&target, SHAPE.with_channels(3));
    d.extend(channel_mse::forward(gpu, &vt, range.clone(), &tt, 10.0, &losses, 0).unwrap());
    d.push(channel_mse::backward(gpu, &vt, range.clone(), &tt, 10.0, &dv, false).unwrap());

    let c = contacts();
    let ct = upload(&c, SHAPE.with_channels(4));
    d.extend(foot_sliding::forward(gpu, FEET, &vt, &ct, 3.0, &losses, 1).unwrap());
    d.push(foot_sliding::backward(gpu, FEET, &vt, &ct, 3.0, &dv).unwrap());

    let b = bones();
    let bt = Bones::new(gpu, &b).unwrap();
    d.extend(bone_length::forward(gpu, &bt, &vt, 2.0, &losses, 2).unwrap());
    d.push(bone_length::backward(gpu, &bt, &vt, 2.0, &dv).unwrap());

    let p = pins();
    let pt = Pins::new(gpu, &p).unwrap();
    let path = Tensor::zeros(gpu, SHAPE.with_channels(3)).unwrap();
    let dpath = Tensor::zeros(gpu, SHAPE.with_channels(3)).unwrap();
    d.push(root_path::forward(gpu, ROOT, &vt, &path).unwrap());
    d.extend(pin::forward(gpu, &pt, &vt, &path, &losses, 3).unwrap());
    d.push(pin::backward(gpu, &pt, &vt, &path, &dv, &dpath).unwrap());
    d.push(root_path::backward(gpu, ROOT, &vt, &path, &dpath, &dv).unwrap());
    gpu.run(&d).unwrap();

    let want_path = reference::root_path::forward(ROOT, SHAPE, &v);
    assert_close("root_path forward", &path.download(gpu).unwrap(), &want_path, 1e-4, 1e-4);
    let got = losses.read(gpu).unwrap();
    let want = [
        reference::channel_mse::forward(SHAPE, &v, range.clone(), &target, 10.0),
        reference::foot_sliding::forward(FEET, SHAPE, &v, &c, 3.0),
        reference::bone_length::forward(&b, SHAPE, &v, 2.0),
        reference::pin::forward(&p, SHAPE, &v, &want_path),
    ];
    assert_close("cost values", &got[..4], &want, 1e-5, 1e-4);

    let mut want_dv = reference::channel_mse::backward(SHAPE, &v, range, &target, 10.0);
    let add = |sum: &mut Vec<f32>, more: &[f32]| sum.iter_mut().zip(more).for_each(|(a, b)| *a += b);
    add(&mut want_dv, &reference::foot_sliding::backward(FEET, SHAPE, &v, &c, 3.0));
    add(&mut want_dv, &reference::bone_length::backward(&b, SHAPE, &v, 2.0));
    let (pin_dv, want_dpath) = reference::pin::backward(&p, SHAPE, &v, &want_path);
    add(&mut want_dv, &pin_dv);
    add(&mut want_dv, &reference::root_path::backward(ROOT, SHAPE, &v, &want_dpath));
    assert_close("pin dpath", &dpath.download(gpu).unwrap(), &want_dpath, 1e-5, 1e-4);
    assert_close("summed cost gradients", &dv.download(gpu).unwrap(), &want_dv, 1e-5, 1e-3);
}

#[test]
fn gpu_matches_reference_interleave() {
    let gpu = gpu();
    let vs = Shape::new(3, 5, 38);
    let ys = Shape::new(3, 10, 19);
    let (y, r) = (seeded(ys.len(), 21), seeded(vs.len(), 22));
    let (scale, offset) = (seeded(5, 23), seeded(5, 24));
    let (yt, st, ot, rt) =
        (upload(&y, ys), upload(&scale, Shape::new(1, 5, 1)), upload(&offset, Shape::new(1, 5, 1)), upload(&r, vs));
    let (v, dy) = (Tensor::zeros(gpu, vs).unwrap(), Tensor::zeros(gpu, ys).unwrap());
    let d = [
        interleave::forward(gpu, &yt, st.view(), ot.view(), &v).unwrap(),
        interleave::backward(gpu, &rt, st.view(), &dy).unwrap(),
    ];
    gpu.run(&d).unwrap();
    assert_close(
        "interleave forward",
        &v.download(gpu).unwrap(),
        &reference::interleave::forward(vs, &y, &scale, &offset),
        1e-6,
        1e-6,
    );
    assert_close(
        "interleave backward",
        &dy.download(gpu).unwrap(),
        &reference::interleave::backward(vs, &r, &scale),
        1e-6,
        1e-6,
    );
}

/// Bone lengths of normalised motion matched to another motion's, as training holds a network's
/// output to its target's body: the reference against finite differences and against the plain cost
/// on the mapped motion, then the GPU against the reference, added into a gradient already there.
#[test]
fn mapped_bone_lengths_match_a_reference_motion() {
    let (v, r) = (motion(41), motion(42));
    let gain: Vec<f32> = seeded(SHAPE.channels, 43).iter().map(|g| 0.5 + g.abs()).collect();
    let offset = seeded(SHAPE.channels, 44);
    let b = bones();
    let map = reference::bone_length::Mapped { gain: &gain, offset: &offset, reference: Some(&r) };
    let dv = reference::bone_length::backward_mapped(&b, SHAPE, &v, Some(&map), 2.0);
    let f = |x: &[f32]| f64::from(reference::bone_length::forward_mapped(&b, SHAPE, x, Some(&map), 2.0));
    assert_gradient("matched bone_length", f, &v, &dv, 400);

    // With fixed lengths, the mapped cost is the plain cost of the mapped motion.
    let mapped: Vec<f32> = v
        .iter()
        .enumerate()
        .map(|(i, x)| x * gain[(i / SHAPE.frames) % SHAPE.channels] + offset[(i / SHAPE.frames) % SHAPE.channels])
        .collect();
    let fixed = reference::bone_length::Mapped { reference: None, ..map };
    let got = reference::bone_length::forward_mapped(&b, SHAPE, &v, Some(&fixed), 2.0);
    let want = reference::bone_length::forward(&b, SHAPE, &mapped, 2.0);
    assert!((got - want).abs() <= 1e-5 * want.abs(), "mapped {got}, plain on the mapped motion {want}");
    // Matching a motion to itself costs nothing.
    let same = reference::bone_length::Mapped { reference: Some(&v), ..map };
    assert!(reference::bone_length::forward_mapped(&b, SHAPE, &v, Some(&same), 2.0) < 1e-9);

    let gpu = gpu();
    let (vt, rt) = (upload(&v, SHAPE), upload(&r, SHAPE));
    let bt = Bones::mapped(gpu, &b, &gain, &offset).unwrap();
    let losses = Losses::new(gpu, 1).unwrap();
    let before = seeded(SHAPE.len(), 45);
    let dvt = upload(&before, SHAPE);
    let target = bone_length::Target::Matching(&rt);
    let mut d = Vec::new();
    d.extend(bone_length::forward_to(gpu, &bt, &vt, target, 2.0, &losses, 0).unwrap());
    d.push(bone_length::backward_to(gpu, &bt, &vt, target, 2.0, &dvt).unwrap());
    gpu.run(&d).unwrap();
    let want = reference::bone_length::forward_mapped(&b, SHAPE, &v, Some(&map), 2.0);
    assert_close("matched bone_length", &losses.read(gpu).unwrap(), &[want], 1e-5, 1e-4);
    let mut want_dv = dv;
    want_dv.iter_mut().zip(&before).for_each(|(a, b)| *a += b);
    assert_close("matched bone_length gradient", &dvt.download(gpu).unwrap(), &want_dv, 1e-5, 1e-3);
    // A reference of another shape is refused.
    let short = upload(&r[..SHAPE.with_frames(36).len()], SHAPE.with_frames(36));
    assert!(bone_length::forward_to(gpu, &bt, &vt, bone_length::Target::Matching(&short), 2.0, &losses, 0).is_err());
    // So is a map that does not reach the bones' channels.
    assert!(Bones::mapped(gpu, &b, &gain[..10], &offset[..10]).is_err());
}

#[test]
fn channel_mse_accumulates_inside_its_range_only() {
    let gpu = gpu();
    let v = motion(31);
    let vt = upload(&v, SHAPE);
    let target = seeded(SHAPE.with_channels(2).len(), 32);
    let tt = upload(&target, SHAPE.with_channels(2));
    let before = seeded(SHAPE.len(), 33);
    let dv = upload(&before, SHAPE);
    gpu.run(&[channel_mse::backward(gpu, &vt, 5..7, &tt, 1.0, &dv, true).unwrap()]).unwrap();
    let mut want = reference::channel_mse::backward(SHAPE, &v, 5..7, &target, 1.0);
    want.iter_mut().zip(&before).for_each(|(a, b)| *a += b);
    assert_close("accumulated", &dv.download(gpu).unwrap(), &want, 1e-6, 1e-5);
}

/// The weighted channel MSE (a fix's term on the values it keeps): the reference against finite
/// differences, then the GPU's loss and gradient against the reference, with half the weights 0
/// and the rest spread over (0, 2), and accumulating into a gradient already there.
#[test]
fn weighted_channel_mse_matches_its_reference_and_finite_differences() {
    let gpu = gpu();
    let v = motion(41);
    let range = 3..12;
    let inner = SHAPE.with_channels(range.len());
    let target = seeded(inner.len(), 42);
    let w: Vec<f32> = seeded(inner.len(), 43).iter().map(|&x| if x < 0.0 { 0.0 } else { 2.0 * x.min(1.0) }).collect();
    let dx = reference::channel_mse::backward_weighted(SHAPE, &v, range.clone(), &target, &w, 10.0);
    let f = |x: &[f32]| f64::from(reference::channel_mse::forward_weighted(SHAPE, x, range.clone(), &target, &w, 10.0));
    assert_gradient("weighted channel_mse", f, &v, &dx, 300);

    let (vt, tt, wt) = (upload(&v, SHAPE), upload(&target, inner), upload(&w, inner));
    let weights = channel_mse::Weights { values: &wt, sum: w.iter().sum() };
    let before = seeded(SHAPE.len(), 44);
    let dv = upload(&before, SHAPE);
    let losses = Losses::new(gpu, 1).unwrap();
    let mut d = Vec::from(
        channel_mse::forward_weighted(gpu, &vt, range.clone(), &tt, Some(weights), 10.0, &losses, 0).unwrap(),
    );
    d.push(channel_mse::backward_weighted(gpu, &vt, range.clone(), &tt, Some(weights), 10.0, &dv, true).unwrap());
    gpu.run(&d).unwrap();
    let want = reference::channel_mse::forward_weighted(SHAPE, &v, range, &target, &w, 10.0);
    assert_close("weighted loss", &losses.read(gpu).unwrap(), &[want], 1e-5, 1e-4);
    let mut want_dv = dx;
    want_dv.iter_mut().zip(&before).for_each(|(a, b)| *a += b);
    assert_close("weighted gradient", &dv.download(gpu).unwrap(), &want_dv, 1e-6, 1e-5);
}
