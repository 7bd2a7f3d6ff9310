//! `eval`'s report: one JSON object, and the text printed from it.

use std::path::Path;

use manifold_model::manifold::Corruption;
use manifold_motion::metrics::{self, JointErrors};
use manifold_motion::{canonical, dataset};

use super::{EvalArgs, METHODS, Tally};

/// The report of a run: totals, by joint and bone, with a corruption the ways of undoing it, the
/// groups, and every clip under "files".
pub(super) fn json(
    tally: &Tally,
    by_joint: &JointErrors,
    args: &EvalArgs,
    corruption: Option<Corruption>,
) -> serde_json::Value {
    let (e, skate_in) = tally.clean.mean();
    let clean = &tally.clean;
    let frames = tally.frames.max(1) as f64;
    let mut json = serde_json::json!({
        "clips": tally.clips,
        "frames": tally.frames,
        "mpjpe_cm": e.mpjpe,
        "mpjpe_world_cm": e.mpjpe_world,
        "foot_skate_cm_per_frame": e.foot_skate,
        "foot_skate_input_cm_per_frame": skate_in,
        "bone_length_error_cm": e.bone_length,
        "root_velocity_error_cm_per_frame": e.root_velocity,
        "yaw_velocity_error_deg_per_frame": e.yaw_velocity,
        "root_drift_cm_per_frame": clean.drift / clean.frames.max(1.0),
        "root_drift_xz_cm_per_frame": e.root_drift,
        "yaw_drift_deg_per_frame": clean.yaw_drift / clean.frames.max(1.0),
        "skating_ratio": clean.ratio / frames,
        "skating_ratio_input": clean.ratio_input / frames,
    });
    json["fixed_offset_cm"] = by_joint.mean_offset().into();
    json["mpjpe_less_fixed_offsets_cm"] = by_joint.mean_less_offset().into();
    json["joints"] = (0..by_joint.mpjpe.len())
        .map(|k| {
            let o = by_joint.offset[k];
            serde_json::json!({
                "joint": canonical::NAMES[k + 1],
                "mpjpe_cm": by_joint.mpjpe[k],
                "fixed_offset_cm": [o.x, o.y, o.z],
                "mpjpe_less_fixed_offset_cm": by_joint.less_offset[k],
                // The bone that ends at this joint (none ends at the hips).
                "bone_length_error_cm": k.checked_sub(metrics::BONES.start - 1).map(|b| tally.bone_sums[b] / frames),
            })
        })
        .collect::<Vec<_>>()
        .into();
    if let Some(c) = corruption {
        add_corruption(&mut json, tally, args, c);
    }
    if !args.group.is_empty() {
        json["groups"] = groups(&tally.rows, &args.group).into();
    }
    json["files"] = tally.rows.clone().into();
    json
}

/// The corrupted input's and its projection's errors, each way of undoing the corruption under
/// "methods", and with `--masks` the gain over the draws.
fn add_corruption(json: &mut serde_json::Value, tally: &Tally, args: &EvalArgs, corruption: Corruption) {
    let (c, _) = tally.corrupted.mean();
    let (p, _) = tally.projected.mean();
    json["corruption"] = args.using.corrupt.clone().into();
    json["corrupted_input_mpjpe_cm"] = c.mpjpe.into();
    json["corrupted_mpjpe_cm"] = p.mpjpe.into();
    json["corrupted_mpjpe_world_cm"] = p.mpjpe_world.into();
    json["corrupted_foot_skate_cm_per_frame"] = p.foot_skate.into();
    json["corrupted_bone_length_error_cm"] = p.bone_length.into();
    let table: serde_json::Map<String, serde_json::Value> = METHODS
        .iter()
        .zip(&tally.methods)
        .filter(|(_, sum)| sum.frames > 0.0)
        .map(|(name, sum)| {
            let (e, _) = sum.mean();
            let mut row = serde_json::json!({
                "mpjpe_cm": e.mpjpe, "mpjpe_world_cm": e.mpjpe_world,
                "foot_skate_cm_per_frame": e.foot_skate, "bone_length_error_cm": e.bone_length,
            });
            if matches!(corruption, Corruption::MissingJoint(_)) {
                row["joint_error_cm"] = (sum.joint / sum.frames).into();
            }
            (name.to_string(), row)
        })
        .collect();
    json["methods"] = table.into();
    if args.masks > 1 {
        json["denoising_over_masks"] = tally.draws.json();
    }
}

/// Each `--group`'s figures, then the rest's (the clips in no group) where there are any.
fn groups(rows: &[serde_json::Value], texts: &[String]) -> Vec<serde_json::Value> {
    let mut groups: Vec<serde_json::Value> = texts
        .iter()
        .map(|text| {
            group_json(rows, text.as_str().into(), |f| dataset::held_out_by_name(f, std::slice::from_ref(text)))
        })
        .collect();
    let rest = group_json(rows, serde_json::Value::Null, |f| !dataset::held_out_by_name(f, texts));
    if rest["clips"].as_u64() != Some(0) {
        groups.push(rest);
    }
    groups
}

/// The figures of the clips among `rows` (`eval`'s per-file JSON) that `member` takes, weighted
/// by each clip's frames, as the totals are: root-local, world and bone error, and with a
/// corruption the denoising gain.
fn group_json(
    rows: &[serde_json::Value],
    name: serde_json::Value,
    member: impl Fn(&Path) -> bool,
) -> serde_json::Value {
    let members: Vec<&serde_json::Value> =
        rows.iter().filter(|row| member(Path::new(row["path"].as_str().unwrap_or_default()))).collect();
    let frames: u64 = members.iter().map(|row| row["frames"].as_u64().unwrap_or(0)).sum();
    let mean = |key: &str| -> serde_json::Value {
        let sum: Option<f64> = members.iter().map(|row| Some(row[key].as_f64()? * row["frames"].as_f64()?)).sum();
        match sum {
            Some(sum) if frames > 0 => (sum / frames as f64).into(),
            _ => serde_json::Value::Null,
        }
    };
    let mut json = serde_json::json!({
        "name": name,
        "clips": members.len(),
        "frames": frames,
        "mpjpe_cm": mean("mpjpe_cm"),
        "mpjpe_world_cm": mean("mpjpe_world_cm"),
        "bone_length_error_cm": mean("bone_length_error_cm"),
        "root_velocity_error_cm_per_frame": mean("root_velocity_error_cm_per_frame"),
    });
    if let (Some(input), Some(projected)) =
        (mean("corrupted_input_mpjpe_cm").as_f64(), mean("corrupted_mpjpe_cm").as_f64())
    {
        json["corrupted_input_mpjpe_cm"] = input.into();
        json["corrupted_mpjpe_cm"] = projected.into();
        json["denoising_gain"] = (input / projected.max(1e-12)).into();
    }
    json
}

/// The `count` clips of highest root-local error, as `name 12.3 cm, …`.
fn worst_clips(rows: &[serde_json::Value], count: usize) -> String {
    let error = |row: &serde_json::Value| row["mpjpe_cm"].as_f64().unwrap_or(f64::NAN);
    let mut order: Vec<&serde_json::Value> = rows.iter().collect();
    order.sort_by(|a, b| error(b).total_cmp(&error(a)));
    let name = |row: &serde_json::Value| {
        let path = Path::new(row["path"].as_str().unwrap_or_default());
        path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
    };
    order.iter().take(count).map(|row| format!("{} {:.2} cm", name(row), error(row))).collect::<Vec<_>>().join(", ")
}

/// The `count` joints of highest root-local error, each with its fixed offset, as
/// `LeftFoot 9.5 cm (offset 5.0), …`.
fn worst_joints(e: &JointErrors, count: usize) -> String {
    let mut order: Vec<usize> = (0..e.mpjpe.len()).collect();
    order.sort_by(|&a, &b| e.mpjpe[b].total_cmp(&e.mpjpe[a]));
    let row =
        |k: usize| format!("{} {:.2} cm (offset {:.2})", canonical::NAMES[k + 1], e.mpjpe[k], e.offset[k].length());
    order.iter().take(count).map(|&k| row(k)).collect::<Vec<_>>().join(", ")
}

/// The report as text, from its JSON: totals, root motion, bones, joints, the worst clips, the
/// groups, and with a corruption its table.
pub(super) fn print(json: &serde_json::Value, by_joint: &JointErrors, args: &EvalArgs) {
    let v = |key: &str| json[key].as_f64().unwrap_or(f64::NAN);
    let drift = |k: usize| json["root_drift_xz_cm_per_frame"][k].as_f64().unwrap_or(f64::NAN);
    println!("{} clips, {} frames at 60 fps", json["clips"], json["frames"]);
    println!("  reconstruction  {:.2} cm root-local, {:.2} cm world", v("mpjpe_cm"), v("mpjpe_world_cm"));
    println!(
        "  root motion     {:.3} cm/frame off in velocity, {:.3}°/frame in turning",
        v("root_velocity_error_cm_per_frame"),
        v("yaw_velocity_error_deg_per_frame")
    );
    println!(
        "  root drift      {:.3} cm/frame steady in a clip (on average {:+.3} sideways, {:+.3} forward), \
         {:.3}°/frame in turning: what grows the world error",
        v("root_drift_cm_per_frame"),
        drift(0),
        drift(1),
        v("yaw_drift_deg_per_frame")
    );
    println!(
        "  foot skating    {:.3} cm/frame on contact frames (input {:.3})",
        v("foot_skate_cm_per_frame"),
        v("foot_skate_input_cm_per_frame")
    );
    println!(
        "  bone lengths    {:.2} cm off; worst the bones that end at {} (--json: `bone_length_error_cm` by joint)",
        v("bone_length_error_cm"),
        worst_bones(&json["joints"], 3)
    );
    println!("  by joint        worst {} (--json lists every joint)", worst_joints(by_joint, 3));
    println!(
        "  fixed offsets   {:.2} cm a joint on average, the same in every frame; without them the error is {:.2} cm",
        v("fixed_offset_cm"),
        v("mpjpe_less_fixed_offsets_cm")
    );
    println!(
        "  skating ratio   {:.3} (input {:.3}; Guided Motion Diffusion's measure on the toes)",
        v("skating_ratio"),
        v("skating_ratio_input")
    );
    if let Some(rows) = json["files"].as_array()
        && rows.len() > 1
    {
        println!("  worst clips     {} (--json lists every clip under \"files\")", worst_clips(rows, 3));
    }
    for group in json["groups"].as_array().into_iter().flatten() {
        print_group(group);
    }
    if !json["methods"].is_null() {
        print_corruption(json, args);
    }
}

/// One `--group` line (or the rest's).
fn print_group(group: &serde_json::Value) {
    let name = group["name"].as_str().map_or_else(|| "the rest".to_string(), |text| format!("group {text:?}"));
    let v = |key: &str| group[key].as_f64().map_or_else(|| "–".to_string(), |v| format!("{v:.2}"));
    let gain = group["denoising_gain"].as_f64().map_or_else(String::new, |g| format!(", {g:.2}× denoising"));
    println!(
        "  {name:<15} {} clips, {} frames: {} cm root-local, {} cm world, {} cm bones{gain}",
        group["clips"],
        group["frames"],
        v("mpjpe_cm"),
        v("mpjpe_world_cm"),
        v("bone_length_error_cm")
    );
}

/// The corrupted input against its projection, the gain over `--masks` draws, and the table of
/// the ways of undoing the corruption.
fn print_corruption(json: &serde_json::Value, args: &EvalArgs) {
    let (c, p) = (json["corrupted_input_mpjpe_cm"].as_f64(), json["corrupted_mpjpe_cm"].as_f64());
    let (c, p) = (c.unwrap_or(f64::NAN), p.unwrap_or(f64::NAN));
    println!("  corrupted       {c:.2} cm; projected back {p:.2} cm ({:.1}× better)", c / p.max(1e-9));
    if args.masks > 1 {
        let over = &json["denoising_over_masks"];
        let g = |key: &str| over[key].as_f64().unwrap_or(f64::NAN);
        println!(
            "  {:<16}{:.3}–{:.3}× better, {:.3}× on average (--seed {} to {})",
            format!("over {} masks", args.masks),
            g("gain_min"),
            g("gain_max"),
            g("gain_mean"),
            args.using.seed,
            args.using.seed.wrapping_add(args.masks - 1)
        );
    }
    println!(
        "  {:<12} {:>10} {:>10} {:>12} {:>10} {:>10}",
        "", "local cm", "world cm", "skate cm/f", "bones cm", "joint cm"
    );
    for name in METHODS {
        let row = &json["methods"][name];
        if row.is_null() {
            continue;
        }
        let v = |key: &str| row[key].as_f64().map_or("".into(), |v| format!("{v:.3}"));
        println!(
            "  {name:<12} {:>10} {:>10} {:>12} {:>10} {:>10}",
            v("mpjpe_cm"),
            v("mpjpe_world_cm"),
            v("foot_skate_cm_per_frame"),
            v("bone_length_error_cm"),
            v("joint_error_cm")
        );
    }
}

/// The `count` bones of highest length error, named by the joint each ends at, as
/// `RightForeArm 4.80, …`, from the report's "joints".
fn worst_bones(joints: &serde_json::Value, count: usize) -> String {
    let mut bones: Vec<(&str, f64)> = joints
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|j| Some((j["joint"].as_str()?, j["bone_length_error_cm"].as_f64()?)))
        .collect();
    bones.sort_by(|a, b| b.1.total_cmp(&a.1));
    bones.iter().take(count).map(|(name, cm)| format!("{name} {cm:.2}")).collect::<Vec<_>>().join(", ")
}
