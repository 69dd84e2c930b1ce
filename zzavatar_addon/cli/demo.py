"""`demo`: the main job on the bundled sample, end to end, in background Blender."""

import argparse
import sys
import time
from pathlib import Path

from . import SAMPLES
from .play import PREVIEW_FRAMES


def add_parser(subparsers):
    """Add the demo subcommand."""
    p = subparsers.add_parser("demo", help="import the sample avatars, drive them from a take through the live "
                                           "session, record, bake, save a .blend and a rendered preview, and "
                                           "draw the viewport's overlays (Blender 5.x)")
    p.add_argument("-o", "--output", default="out", metavar="OUTDIR", help="output folder (default: out)")
    p.add_argument("--samples", default=str(SAMPLES), metavar="DIR", help="the sample_assets folder")
    p.add_argument("--take", default=None, metavar="SOURCE",
                   help="the performance: a .zztake, Kinect v2 .csv or .bvh (default: the sample take), "
                        "or vmc://HOST:PORT to record a VMC sender first (with --seconds)")
    p.add_argument("--seconds", type=float, default=None, metavar="N",
                   help="with --take vmc://HOST:PORT: how long to record the VMC sender")
    p.add_argument("--preview-frames", type=int, default=PREVIEW_FRAMES, metavar="N",
                   help=f"frames in the preview (default {PREVIEW_FRAMES})")
    p.set_defaults(func=run)


def run(args, out=sys.stdout):
    """Run the demo; returns the exit status."""
    import bpy

    from .play import registered

    samples, output = Path(args.samples), Path(args.output).resolve()
    output.mkdir(parents=True, exist_ok=True)
    return registered(bpy, lambda: _demo(bpy, samples, output, out, args))


def _demo(bpy, samples, output, out, args):
    from ..blender.avatar import import_avatar
    from ..blender.bake import bake_take
    from ..blender.driver import AvatarDriver
    from ..blender.preview import render_still
    from ..core.errors import ZZError, report_error
    from ..motion.pipeline import MotionPipeline
    from ..motion.retarget import Retargeter, calibrate
    from ..session.live import DrivenAvatar, LiveSession
    from ..sources.factory import source_for_path
    from ..takes.format import TakeWriter
    from .convert import run as convert
    from .play import Progress, TickClock, capture, drive, is_live, render_preview, statistics

    started = time.perf_counter()
    shown, armatures = [], []
    take_path = Path(args.take) if args.take else samples / "takes" / "sample_take.zztake"
    if args.take and is_live(argparse.Namespace(source=args.take, seconds=args.seconds)):
        take_path = capture(argparse.Namespace(source=args.take, seconds=args.seconds,
                                               blend=str(output / "vmc_capture.blend")), out)
    try:
        for k, name in enumerate(("humanoid", "creature")):
            armature, mesh, warnings = import_avatar(bpy.context, samples / name / f"{name}.obj")
            armature.location.x = 2.0 * k
            shown.append(mesh)
            armatures.append(armature)
            print(f"imported {name}: {len(armature.data.bones)} bones, {len(mesh.vertex_groups)} groups, "
                  f"{len(mesh.data.polygons)} faces" + "".join(f"\n  warning: {w}" for w in warnings), file=out)
        sk_files = sorted(str(p) for p in samples.rglob("*.sk"))
        status = convert(argparse.Namespace(inputs=sk_files, output=str(output / "bvh"), jobs=1),
                         ".sk", ".bvh", out=out)

        # The live session, tick by tick at the viewport timer's 60 Hz, both avatars, recording.
        clock = TickClock()
        source = source_for_path(take_path, clock=clock, threaded=False)
        session = LiveSession(source, clock=clock)
        if not source.available():  # loads the recording, for the calibration below
            raise source.problem or ZZError(f"the {source.kind} source is not available")
        pipelines = {}
        for armature in armatures:
            driver = AvatarDriver(armature)
            if armature.name.startswith("creature"):
                # The creature keeps its own stance: the user's first half second is its rest.
                first = [source.recording.sample(i) for i in range(min(15, len(source.recording)))]
                pipeline = MotionPipeline(Retargeter(driver.skeleton, calibrate(first)))
                print(f"{armature.name}: retargeted, calibrated on the first {len(first)} samples", file=out)
            else:
                pipeline = MotionPipeline.for_skeleton(driver.skeleton)
            pipelines[armature.name] = pipeline
            session.add_avatar(DrivenAvatar(armature.name, pipeline, driver.apply))
        session.start()
        record = output / "demo_take.zztake"
        session.start_recording(TakeWriter(record, source.kind, overwrite=True,
                                           meta={"name": "demo_take", "source": str(take_path)},
                                           **source.take_layout))
        try:
            work = drive(session, source, armatures[0], out)
        finally:
            session.stop()
        print(statistics(session, work), file=out)
        print(f"recorded {record} ({session.stats.recorded} samples)", file=out)

        # Bake the recorded take onto both avatars, as Stop does.
        scene = bpy.context.scene
        actions = []
        for armature in armatures:
            actions.append(bake_take(armature, record, scene=scene, name=f"demo_take {armature.name}",
                                     solver=pipelines[armature.name],
                                     progress=Progress(f"bake {armature.name}", out)))
        lo, hi = (int(v) for v in actions[0].frame_range)
        scene.frame_start, scene.frame_end = lo, hi
        print(f"baked {len(actions)} actions: frames {lo}..{hi} at {scene.render.fps} fps, "
              f"{len(armatures[0].pose.bones)} bones each", file=out)
    except ZZError as exc:
        return report_error(exc)
    blend = output / "demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    preview = output / ("demo.mp4" if bpy.app.build_options.codec_ffmpeg else "preview/demo.png")
    files = render_preview(bpy, bpy.context, preview, shown, armatures[0], actions[0], args.preview_frames)
    scene.frame_set((lo + hi) // 2)
    picture = render_still(bpy.context, output / "demo.png", shown)
    print(f"saved {blend}\nrendered preview {files[0]}" + (f" ... ({len(files)} images)" if len(files) > 1 else "")
          + f"\nrendered {picture}", file=out)
    status = max(status, _overlay_picture(bpy, samples, output, out))
    print(f"demo took {time.perf_counter() - started:.1f} s", file=out)
    return status


def _overlay_picture(bpy, samples, output, out):
    """The viewport's overlays drawn offscreen, on a fresh scene, where this Blender can draw."""
    from ..blender.overlay import gpu_problem
    from .overlay import PICTURE, draw_picture
    problem = gpu_problem()
    if problem is not None:
        (output / PICTURE).unlink(missing_ok=True)
        print(f"overlay picture not drawn: {problem}; `make demo` draws {PICTURE} with the Blender 5.x "
              f"venv when there is one (python -m zzavatar_addon overlay -o OUTDIR)", file=out)
        return 0
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return draw_picture(bpy, samples, output, out)
