"""`overlay`: what the viewport shows during a session, drawn offscreen by the overlay's own
drawing functions, to OUTDIR/demo_overlay.png (Blender 5.x: 4.2's bpy module has no GPU)."""

import sys
import time
from pathlib import Path

import numpy as np

from . import SAMPLES

PICTURE = "demo_overlay.png"
PANEL = (480, 360)        # pixels of each of the two pictures, side by side
AT_SECONDS = 4.0          # how far into the take the debug-view picture is
DISTANCE = 2.0           # the camera's distance in diagonals of the avatar's box
SENSOR_WAIT = 10.0        # seconds to wait for the emulated Kinect's first depth frame


def add_parser(subparsers):
    """Add the overlay subcommand."""
    p = subparsers.add_parser(
        "overlay", help="draw what the viewport shows during a session to OUTDIR/demo_overlay.png: the debug "
                        "skeleton over the avatar playing the sample take, and the emulated Kinect's depth image "
                        "behind the avatar (needs Blender 5.x's bpy module: 4.2's has no GPU in background mode)")
    p.add_argument("-o", "--output", default="out", metavar="OUTDIR", help="output folder (default: out)")
    p.add_argument("--samples", default=str(SAMPLES), metavar="DIR", help="the sample_assets folder")
    p.add_argument("--at", type=float, default=AT_SECONDS, metavar="SECONDS",
                   help=f"the moment of the take shown (default {AT_SECONDS:g} s)")
    p.set_defaults(func=run)


def run(args, out=sys.stdout):
    """Draw the picture on an empty scene; returns the exit status."""
    import bpy

    from .play import registered
    output = Path(args.output).resolve()
    output.mkdir(parents=True, exist_ok=True)
    return registered(bpy, lambda: draw_picture(bpy, Path(args.samples), output, out, args.at))


def draw_picture(bpy, samples, output, out, at=AT_SECONDS):
    """Write output/demo_overlay.png from the empty scene; returns the exit status (2 with one
    line saying why when this Blender cannot draw offscreen, and no stale picture left)."""
    from ..blender import overlay
    from ..core.errors import ZZError, report_error
    path = output / PICTURE
    problem = overlay.gpu_problem()
    if problem is not None:
        path.unlink(missing_ok=True)
        return report_error(ZZError(f"the overlay picture is not drawn: {problem}"))
    started = time.perf_counter()
    from ..blender.avatar import import_avatar
    armature, mesh, _ = import_avatar(bpy.context, samples / "humanoid" / "humanoid.obj")
    try:
        left, said = _debug_view(bpy, samples / "takes" / "sample_take.zztake", armature, mesh, output, at)
        right, told = _depth_background(bpy, mesh, output)
    except ZZError as exc:
        return report_error(exc)
    save_png(bpy, np.concatenate([left, right], axis=1), path)
    print(f"drew {path} ({2 * PANEL[0]}x{PANEL[1]}) in {time.perf_counter() - started:.1f} s, with the "
          f"viewport's overlay functions offscreen:\n  left: {said}\n  right: {told}", file=out)
    return 0


def _debug_view(bpy, take, armature, mesh, output, at):
    """The D key's picture: the avatar playing the take at `at` seconds, the sensor's
    skeleton drawn over the Workbench render from the scene camera."""
    from ..blender import overlay, runtime
    from ..blender.preview import frame_camera, render_still
    from ..motion.sample import INFERRED, TRACKED
    from ..session.live import TICK_RATE
    from ..sources.files import TakeSource
    from .play import TickClock
    context, scene = bpy.context, bpy.context.scene
    clock = TickClock()
    rt = runtime.start(context, source=TakeSource(take, clock=clock, threaded=False))
    try:
        scene.zzavatar.debug_view = True
        overlay.sync(scene, rt)   # as the D key does
        for _ in range(round(at * TICK_RATE)):
            clock.advance(1 / TICK_RATE)
            runtime.tick(context)
        context.view_layer.update()
        # framed as it stands now, from far enough for a person in a landscape picture
        frame_camera(context, [mesh.evaluated_get(context.evaluated_depsgraph_get())], distance=DISTANCE)
        render = render_still(context, output / "overlay_render.png", [], PANEL)
        geometry = overlay.skeleton_geometry(rt)
        image = bpy.data.images.load(str(render))
        pixels = overlay.render_offscreen(*PANEL, images=[image], geometry=geometry,
                                          view_projection=overlay.camera_view_projection(scene.camera, *PANEL))
        states = [s for avatar in rt.session.avatars if avatar.sample is not None for s in avatar.sample.states]
    finally:
        runtime.stop()
    bpy.data.images.remove(image)
    render.unlink()
    said = (f"the sample take at {at:g} s, the debug skeleton ({len(geometry[0]) // 2} bones, "
            f"{states.count(TRACKED)} joints tracked, {states.count(INFERRED)} inferred) over the Workbench render")
    return pixels, said


def _depth_background(bpy, mesh, output):
    """The F key's depth picture: the emulated Kinect's depth image behind the avatar (a
    transparent Workbench render over it, as the viewport draws the scene over the
    background), as the panel's Kinect v1 source with Emulate ticked shows it."""
    from ..blender import overlay, runtime
    from ..blender.preview import render_still
    from ..core.errors import ZZError
    context, scene = bpy.context, bpy.context.scene
    settings = scene.zzavatar
    settings.source, settings.emulate, settings.background = "KINECT", True, "DEPTH"
    rt = runtime.start(context)
    source = rt.session.source
    try:
        end = time.monotonic() + SENSOR_WAIT
        while overlay.background_image(scene) is None and time.monotonic() < end:
            runtime.tick(context)
            time.sleep(0.01)
        background = overlay.background_image(scene)
        if background is None:
            raise ZZError(f"the emulated Kinect sent no depth frame in {SENSOR_WAIT:g} s ({source.status})")
        context.view_layer.update()
        render = render_still(context, output / "overlay_render.png", [], PANEL, transparent=True)
        image = bpy.data.images.load(str(render))
        geometry = overlay.skeleton_geometry(rt)
        pixels = overlay.render_offscreen(*PANEL, images=[background, image], geometry=geometry,
                                          view_projection=overlay.camera_view_projection(scene.camera, *PANEL))
        status, size = source.status, tuple(background.size)
    finally:
        runtime.stop()
    bpy.data.images.remove(image)
    render.unlink()
    told = (f"the emulated Kinect's depth image ({size[0]}x{size[1]}, {status}) behind the avatar"
            + (f", the skeleton it tracks ({len(geometry[0]) // 2} bones)" if geometry[0] else
               ": the emulator's scene (a wall and a moving sphere) has no person, so no skeleton"
               " and the avatar at rest"))
    return pixels, told


def save_png(bpy, linear, path):
    """Save float RGBA pixels (linear colour, rows bottom-up) as an 8-bit sRGB PNG."""
    height, width = linear.shape[:2]
    rgb = np.clip(linear[..., :3], 0.0, 1.0)
    srgb = np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * rgb ** (1 / 2.4) - 0.055)
    rgba = np.concatenate([srgb, np.ones((height, width, 1), np.float32)], axis=2).astype(np.float32)
    image = bpy.data.images.new("ZZavatar Overlay Picture", width, height)
    try:
        image.pixels.foreach_set(rgba.ravel())
        image.filepath_raw = str(path)
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)
    return path
