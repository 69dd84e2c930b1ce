"""`retarget`: bake BVH files or takes onto a rigged character (glTF, GLB, VRM, FBX, .blend) and save each as a .blend."""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..core.errors import ZZError

EXPORTS = ("fbx", "glb", "bvh")


def add_parser(subparsers):
    p = subparsers.add_parser("retarget", help="bake BVH files or takes onto a rigged character, one .blend each")
    p.add_argument("sources", nargs="+", metavar="SOURCE", help=".bvh, .zztake or Kinect v2 .csv files")
    p.add_argument("--rig", required=True, metavar="CHARACTER", help="the character: .blend, .glb, .gltf, .fbx or .vrm")
    p.add_argument("--map", metavar="PRESET.json", help="a bone-map preset (default: the automatic map)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the .blend files")
    p.add_argument("--export", choices=EXPORTS, help="also export the animated character")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="files baked at once (separate processes)")
    p.add_argument("--render", action="store_true", help="also render a Workbench PNG of one frame")
    p.add_argument("--render-frame", type=float, default=0.5, metavar="F",
                   help="where in the take the PNG is, as a fraction of it (default 0.5)")
    p.set_defaults(func=run)


def _load_rig(bpy, path, preset):
    from ..blender.character import import_character
    from ..blender.rig_driver import make_rig_avatar
    from ..core.bone_map import load_preset
    path = Path(path)
    if path.suffix.lower() == ".blend":
        if not path.is_file():
            raise ZZError("no such file", path)
        bpy.ops.wm.open_mainfile(filepath=str(path.resolve()))
        arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
        if len(arms) != 1:
            raise ZZError(f"the file holds {len(arms)} armatures, not one character", path)
        arm = arms[0]
        bone_map = None
    else:
        arm, bone_map = import_character(bpy.context, path)
    if preset:
        bone_map = load_preset(preset, [b.name for b in arm.data.bones])
    if preset or not len(arm.zzavatar.bone_map):
        make_rig_avatar(arm, bone_map)
    return arm


def _one(bpy, source, args, out):
    from ..blender.bake import bake_take
    from .play import registered
    source = Path(source)

    def body():
        arm = _load_rig(bpy, args.rig, args.map)
        scene = bpy.context.scene
        action = bake_take(arm, source, scene=scene)
        lo, hi = (int(round(v)) for v in action.frame_range)
        scene.frame_start, scene.frame_end = lo, hi
        outdir = Path(args.output)
        outdir.mkdir(parents=True, exist_ok=True)
        blend = outdir / f"{source.stem}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend.resolve()))
        done = [blend.name]
        if args.export == "bvh":
            for o in bpy.context.view_layer.objects:
                o.select_set(o is arm)
            bpy.context.view_layer.objects.active = arm
            bpy.ops.export_anim.bvh(filepath=str((outdir / f"{source.stem}.bvh").resolve()), frame_start=lo,
                                    frame_end=hi)
            done.append(f"{source.stem}.bvh")
        elif args.export == "fbx":
            bpy.ops.export_scene.fbx(filepath=str((outdir / f"{source.stem}.fbx").resolve()), bake_anim=True)
            done.append(f"{source.stem}.fbx")
        elif args.export == "glb":
            bpy.ops.export_scene.gltf(filepath=str((outdir / f"{source.stem}.glb").resolve()),
                                      export_format="GLB", export_animations=True)
            done.append(f"{source.stem}.glb")
        if args.render:
            done.append(render_still(bpy, arm, outdir / f"{source.stem}.png", args.render_frame).name)
        print(f"{source}: {hi - lo + 1} frames onto '{arm.name}' -> {', '.join(done)}", file=out)
        return 0

    return registered(bpy, body)


def render_still(bpy, arm, path, where=0.5, size=(320, 400)):
    """A Workbench PNG of the character at a fraction of its action."""
    from ..blender.preview import frame_camera, setup_workbench
    scene = bpy.context.scene
    lo, hi = (int(round(v)) for v in arm.animation_data.action.frame_range)
    scene.frame_set(int(lo + where * (hi - lo)))
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.visible_get()]
    setup_workbench(scene, size)
    # In front of the character as it stands on that frame: its left from the posed hips, up the world's.
    from ..blender.rig_driver import driver_for
    m, names = driver_for(arm).avatar.map, driver_for(arm).avatar.names
    world = arm.matrix_world
    left = np.array(world @ arm.pose.bones[names[m["HIP_LEFT"]]].head) - np.array(
        world @ arm.pose.bones[names[m["HIP_RIGHT"]]].head)
    left[2] = 0.0
    left /= max(np.linalg.norm(left), 1e-9)
    forward = np.cross(left, [0.0, 0.0, 1.0])
    frame_camera(bpy.context, meshes or [arm], direction=tuple(forward - 0.35 * left + [0.0, 0.0, 0.25]))
    path = Path(path).resolve()
    scene.render.filepath = str(path)
    settings = scene.render.image_settings
    if getattr(settings, "media_type", None) is not None:
        settings.media_type = "IMAGE"
    settings.file_format = "PNG"
    bpy.ops.render.render(write_still=True)
    return path


def run(args, out=sys.stdout):
    """Bake each source; one line per file, errors per file without stopping the others; exit 2 if any failed."""
    if args.jobs > 1 and len(args.sources) > 1:
        return _parallel(args, out)
    import bpy
    failed = 0
    for source in args.sources:
        try:
            if not Path(source).is_file():
                raise ZZError("no such file", source)
            _one(bpy, source, args, out)
        except ZZError as exc:
            failed += 1
            print(f"error: {exc}", file=sys.stderr)
    status = 2 if failed else 0
    if args.export == "glb" and bpy.app.version < (4, 3, 0) and out is sys.stdout:
        # Blender 4.2's bpy module crashes while the interpreter exits after its glTF exporter ran
        # (a plain import + export + exit does it too); everything is written: leave without the teardown.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


def _parallel(args, out):
    """Each source in its own process (bpy is one scene per process)."""
    base = [sys.executable, "-m", "zzavatar_addon", "retarget", "--rig", args.rig, "-o", args.output]
    base += (["--map", args.map] if args.map else []) + (["--export", args.export] if args.export else [])
    base += ["--render", "--render-frame", str(args.render_frame)] if args.render else []

    def one(source):
        return subprocess.run(base + [source], capture_output=True, text=True)

    status = 0
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for result in pool.map(one, args.sources):
            for line in result.stdout.splitlines():
                if line.strip() and not line.startswith(("Info", "INFO", "Read", "|", "+")) and ": " in line:
                    print(line, file=out)
            for line in result.stderr.splitlines():
                if line.startswith("error:"):
                    print(line, file=sys.stderr)
            status = max(status, result.returncode)
    return status
