"""Blender as the real client of Manifold's BVH: import a file headlessly and compare every joint's
world position, frame by frame, with the positions Manifold computed.

    blender -b --python scripts/blender-check.py -- EXPORTED.bvh OURS.json TOLERANCE

OURS.json: {"joints": [names], "positions": [[[x, y, z] per joint] per frame]} in the BVH's Y-up axes.
Prints one JSON line with the frames, joints and max/mean error, and exits 1 past TOLERANCE.
"""

import builtins
import json
import sys

import bpy

# Debian's Blender 3.4 importer opens files with mode 'rU', which Python 3.11 refuses.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

bvh_path, ours_path, tolerance = sys.argv[sys.argv.index("--") + 1 :][:3]
tolerance = float(tolerance)

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(
    filepath=bvh_path,
    global_scale=1.0,
    rotate_mode="NATIVE",
    axis_forward="-Z",
    axis_up="Y",
    update_scene_fps=True,
    update_scene_duration=True,
)
armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")

with _open(ours_path) as f:
    ours = json.load(f)

scene = bpy.context.scene
worst, total, count = 0.0, 0.0, 0
for frame, expected in enumerate(ours["positions"]):
    scene.frame_set(frame + 1)  # scene frame f is BVH frame f - 1
    for name, (x, y, z) in zip(ours["joints"], expected):
        head = armature.matrix_world @ armature.pose.bones[name].head
        # Blender is Z-up: (X, Y, Z) = (x, -z, y).
        error = ((head.x - x) ** 2 + (head.y + z) ** 2 + (head.z - y) ** 2) ** 0.5
        worst = max(worst, error)
        total += error
        count += 1

report = {"frames": len(ours["positions"]), "joints": len(ours["joints"]), "max_error": worst, "mean_error": total / max(count, 1)}
print("BLENDER-CHECK " + json.dumps(report))
sys.exit(0 if worst <= tolerance else 1)
