# tests/blender_import.py - imports a bpc glTF / GLB (or BVH) in Blender headless and checks the armature's bone
# count and the animation's frame count.
#   blender -b --factory-startup --python-exit-code 1 -P tests/blender_import.py -- FILE MIN_BONES FRAMES FPS
# glTF keyframe times are converted at the scene's frame rate, so the scene is set to the motion's FPS first.
# Two workarounds for Debian's Blender 3.4 (Python 3.11, numpy 1.24) are applied below.
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
path, min_bones, frames, fps = argv[0], int(argv[1]), int(argv[2]), int(argv[3])

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = fps
scene.render.fps_base = 1.0
if path.lower().endswith((".gltf", ".glb")):
    # Debian's Blender 3.4 glTF importer uses np.bool, which numpy >= 1.24 removed: restore the aliases.
    import numpy as np

    for _name, _type in (("bool", bool), ("int", int), ("float", float), ("object", object)):
        if _name not in np.__dict__:
            setattr(np, _name, _type)
    bpy.ops.import_scene.gltf(filepath=path)
else:
    # Debian's Blender 3.4 BVH importer opens the file with mode 'rU', which its Python 3.11 rejects
    # ("invalid mode: 'rU'"): give the importer's module an open() without the 'U'.
    from io_anim_bvh import import_bvh

    if not getattr(import_bvh, "_bpc_open_patched", False):
        import builtins

        def _open(file, mode="r", *args, **kwargs):
            return builtins.open(file, mode.replace("U", ""), *args, **kwargs)

        import_bvh.open = _open
        import_bvh._bpc_open_patched = True
    # BVH in metres (bpc generate --units m): no scaling needed; the frame rate comes from the file
    bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, use_fps_scale=False, update_scene_fps=True,
                            update_scene_duration=True)

arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
assert len(arms) == 1, "expected 1 armature, got %d" % len(arms)
arm = arms[0]
bones = arm.data.bones
short = [b.name for b in bones if b.length < 1e-4]
actions = list(bpy.data.actions)
assert actions, "no animation imported"
lo, hi = actions[0].frame_range
n = int(round(hi - lo)) + 1
keys = max(len(fc.keyframe_points) for fc in actions[0].fcurves)
print("blender %s: %d bones, %d zero-length, action '%s' frames %g..%g (%d), %d keyframes per curve" %
      (bpy.app.version_string, len(bones), len(short), actions[0].name, lo, hi, n, keys))
assert len(bones) >= min_bones, "only %d bones (expected at least %d)" % (len(bones), min_bones)
assert not short, "zero-length bones: %s" % ", ".join(short)
assert n == frames, "the animation has %d frames, expected %d" % (n, frames)
# the armature is about human-sized (metres): 1 to 2.5 m tall in the rest pose
zs = [(arm.matrix_world @ b.head_local).z for b in bones] + [(arm.matrix_world @ b.tail_local).z for b in bones]
ys = [(arm.matrix_world @ b.head_local).y for b in bones] + [(arm.matrix_world @ b.tail_local).y for b in bones]
height = max(max(zs) - min(zs), max(ys) - min(ys))
print("rest height %.3f m" % height)
assert 0.5 < height < 2.5, "the skeleton is %.3f m tall: wrong units" % height
print("OK")
