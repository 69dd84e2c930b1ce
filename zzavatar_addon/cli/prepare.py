"""`prepare`: bare humanoid meshes to avatars (OBJ with joint groups, MTL, textures, .bvh, .sk), in Blender."""

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from . import SAMPLES

UP = ("auto", "y", "z")
FACING = ("auto", "+y", "-y", "+x", "-x")


def add_parser(subparsers):
    """Add the prepare subcommand."""
    p = subparsers.add_parser("prepare", help="make avatars from bare humanoid meshes: fit the 25 joints, "
                                              "weight the skin, write the report's OBJ + BVH + .sk")
    p.add_argument("inputs", nargs="+", metavar="MESH", help="mesh files (.obj, .ply, .stl, .glb, .gltf, .fbx; .dae on Blender 4.x)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="output folder: one folder per mesh, OUTDIR/NAME/NAME.obj and beside it .mtl, "
                        "textures, .bvh, .sk and NAME_prepare.txt (what was found)")
    p.add_argument("--up", choices=UP, default="auto", help="the file's up axis (default: found from the shape)")
    p.add_argument("--facing", choices=FACING, default="auto",
                   help="the way the body faces in the file (default: found from the feet)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="prepare N meshes at once (processes)")
    p.add_argument("--render", action="store_true",
                   help="also render NAME_fit.png (the fitted bones in the skin) and NAME_wave.png (the avatar "
                        "driven by the sample take, mid-wave)")
    p.set_defaults(func=run)


def prepare_one(src, output, up, facing, out=None, render=False):
    """Prepare one mesh in this process's Blender (the add-on registered, an empty scene first); (src,
    the OBJ written or None, the report's lines or the error)."""
    import bpy

    from .play import registered
    return registered(bpy, lambda: _prepare(bpy, src, output, up, facing, out, render))


def _prepare(bpy, src, output, up, facing, out, render):
    from ..blender.prepare import prepare_file
    from ..core.errors import ZZError
    say = (lambda text: print(f"    {Path(src).name}: {text}", file=out, flush=True)) if out else None
    folder = Path(output) / Path(src).stem
    try:
        take = SAMPLES / "takes" / "sample_take.zztake" if render else None
        obj_path, _, _, lines = prepare_file(bpy.context, src, folder, up, facing, say, take)
    except ZZError as exc:
        return str(src), None, str(exc) if exc.path else f"{src}: {exc}"
    except OSError as exc:
        return str(src), None, f"{exc.filename or src}: {exc.strerror or exc}"
    except Exception as exc:   # a bug must not stop the batch; say what it was
        return str(src), None, f"{src}: internal error {type(exc).__name__}: {exc}"
    return str(src), str(obj_path), lines


def run(args, out=sys.stdout):
    """Prepare every mesh; exit status 1 when any failed."""
    files = [Path(p) for p in args.inputs]
    total = len(files)
    jobs = max(1, min(args.jobs, total))
    started = time.perf_counter()
    if jobs == 1:
        results = (prepare_one(f, args.output, args.up, args.facing, out, args.render) for f in files)
        failed = _report(results, total, out)
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"), initializer=_fresh_path) as pool:
            futures = [pool.submit(prepare_one, f, args.output, args.up, args.facing, None, args.render)
                       for f in files]
            failed = _report((f.result() for f in futures), total, out)
    print(f"{total - failed} of {total} prepared, {failed} failed "
          f"({time.perf_counter() - started:.1f} s)", file=out)
    return 1 if failed else 0


def _fresh_path():
    """A worker starts with its parent's sys.path; once bpy is imported that has Blender's own script
    folders first, whose `bpy` package cannot be imported without Blender: drop them."""
    import os
    sys.path[:] = [p for p in sys.path if f"{os.sep}bpy{os.sep}" not in p]


def _report(results, total, out):
    failed = 0
    for k, (src, obj_path, detail) in enumerate(results, 1):
        if obj_path is None:
            failed += 1
            print(f"[{k}/{total}] FAILED {detail}", file=out, flush=True)
        else:
            skin = next((line for line in detail if line.startswith("skin: ")), "")
            print(f"[{k}/{total}] {src} -> {obj_path} ({skin})", file=out, flush=True)
    return failed
