"""`play` and `bake`: drive an avatar from a take, Kinect v2 CSV or BVH tick by tick, or bake a take to an Action."""

import argparse
import sys
import time
from pathlib import Path

from ..core.errors import ZZError
from ..session import catalog
from ..session.live import TICK_RATE
from . import SAMPLES

DEFAULT_AVATAR = SAMPLES / "humanoid" / "humanoid.obj"
PREVIEW_FRAMES = 48            # frames a rendered preview shows
PREVIEW_SIZE = (480, 360)      # pixels


class TickClock:
    """Virtual time advanced one tick at a time, plus the wall time spent inside the tick (for latency).

    Before the first tick it stands at 0: the wall time spent setting up (loading the source,
    the avatar) must not shift when the source's samples fall due (29 or 30 samples in the first
    second of a 30 fps take depended on the machine's speed)."""

    def __init__(self):
        self.base = 0.0
        self._wall = None

    def advance(self, dt):
        self.base += dt
        self._wall = time.perf_counter()

    def __call__(self):
        return self.base if self._wall is None else self.base + (time.perf_counter() - self._wall)


def _described(choices, default):
    return "; ".join(f"{c.name}: {c.description}" for c in choices) + f" (default: {default})"


def _filter_options(p):
    """An option for every filter parameter and the dead band, grouped by the filters that take them."""
    added = set()
    for choice in catalog.FILTERS:
        new = [q for q in choice.params if q.name not in added]
        if not new:
            continue
        users = [c.name for c in catalog.FILTERS if any(q in c.params for q in new)]
        group = p.add_argument_group(f"{choice.label} filter (--filter {' or '.join(users)})")
        for q in new:
            _option(group, q)
            added.add(q.name)
    group = p.add_argument_group("dead band (the report's delta p)")
    group.add_argument("--dead-band", dest="use_threshold", action="store_true",
                       help="hold each bone until it turns more than --threshold")
    _option(group, catalog.THRESHOLD)


def _option(group, param):
    if isinstance(param.default, bool):
        group.add_argument(param.option, dest=param.name, action="store_true", help=param.description)
        return
    unit = " radians" if param.subtype == "ANGLE" else ""
    group.add_argument(param.option, dest=param.name, type=_bounded(param), default=param.default, metavar="N",
                       help=f"{param.description} (default: {param.default}{unit})")


def _bounded(param):
    """An argparse type: the setting's int or float, within its min and max (as the panel holds it)."""
    kind = int if isinstance(param.default, int) else float

    def convert(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {'an integer' if kind is int else 'a number'}: '{text}'") from None
        if param.min is not None and value < param.min:
            raise argparse.ArgumentTypeError(f"{value} is less than {param.min:g}, the least it takes")
        if param.max is not None and value > param.max:
            raise argparse.ArgumentTypeError(f"{value} is more than {param.max:g}, the most it takes")
        return value

    convert.__name__ = kind.__name__
    return convert


def pipeline(skeleton, args):
    """An avatar's MotionPipeline from the command line's solver, filter, its parameters, dead band and facing."""
    from ..session.settings import build_pipeline, pipeline_settings
    return build_pipeline(skeleton, **pipeline_settings(args))


def _common(p):
    p.add_argument("source", metavar="SOURCE", help="a take (.zztake), Kinect v2 CSV (.csv) or BVH (.bvh), "
                                                    "or vmc://HOST:PORT to listen for a VMC sender (with --seconds)")
    p.add_argument("--seconds", type=float, default=None, metavar="N",
                   help="with vmc://HOST:PORT: how long to listen (the live capture's length)")
    p.add_argument("--avatar", default=str(DEFAULT_AVATAR), metavar="OBJ",
                   help="the avatar's .obj (its .bvh/.sk beside it); default: the sample humanoid")
    p.add_argument("--solver", choices=catalog.names(catalog.SOLVERS), default=catalog.DEFAULT_SOLVER,
                   help=_described(catalog.SOLVERS, catalog.DEFAULT_SOLVER))
    p.add_argument("--filter", choices=catalog.names(catalog.FILTERS), default=catalog.DEFAULT_FILTER,
                   help=_described(catalog.FILTERS, catalog.DEFAULT_FILTER))
    p.add_argument("--facing", choices=catalog.names(catalog.FACINGS), default=catalog.DEFAULT_FACING,
                   help=_described(catalog.FACINGS, catalog.DEFAULT_FACING))
    p.add_argument("--fps", type=float, default=None, help="scene frame rate (default: Blender's 24)")
    p.add_argument("--blend", metavar="OUT.blend", help="save the .blend here")
    _filter_options(p)


def add_parser(subparsers):
    """Add the play and bake subcommands."""
    p = subparsers.add_parser("play", help="drive an avatar from a take, Kinect v2 CSV or BVH tick by tick")
    _common(p)
    p.add_argument("--realtime", action="store_true",
                   help="play at the source's own pace (default: as fast as possible)")
    p.add_argument("--tick-rate", type=float, default=TICK_RATE, metavar="HZ",
                   help=f"session ticks per second of source time (default {TICK_RATE:g}, as the viewport timer)")
    p.add_argument("--record", metavar="TAKE", help="record the raw samples to this new .zztake")
    p.add_argument("--bake", action="store_true", help="bake the recorded take (or the source) to an Action")
    p.add_argument("--render", metavar="OUT", help="render a Workbench preview: OUT.mp4 (FFmpeg) or OUT.png "
                                                 "(an image strip OUT_0001.png ... without FFmpeg, or for .png)")
    p.add_argument("--render-frames", type=int, default=PREVIEW_FRAMES, metavar="N",
                   help=f"frames in the preview (default {PREVIEW_FRAMES})")
    p.add_argument("--frames", type=int, default=None, metavar="N", help="stop after N ticks")
    p.set_defaults(func=run_play)
    b = subparsers.add_parser("bake", help="bake a take (or CSV/BVH) onto an avatar as an Action, write a .blend")
    _common(b)
    b.add_argument("--zero-phase", action="store_true", help="run the filter forward and backward (no lag)")
    b.add_argument("--interpolation", choices=("CONSTANT", "LINEAR", "BEZIER"), default="LINEAR")
    b.add_argument("--user", type=int, default=None, help="the user id to bake (default: the first)")
    b.add_argument("--name", default=None, help="the Action's name (default: the take's)")
    b.add_argument("--bvh", metavar="OUT.bvh", help="also export the baked Action to BVH")
    b.set_defaults(func=run_bake)


class Progress:
    """A one-line progress display on a stream (carriage return on a terminal, lines of 10% otherwise)."""

    def __init__(self, label, out):
        self.label, self.out = label, out
        self.tty = hasattr(out, "isatty") and out.isatty()
        self.shown = -1

    def __call__(self, fraction):
        pct = int(100 * min(max(fraction, 0.0), 1.0))
        if self.tty:
            if pct != self.shown:
                self.out.write(f"\r{self.label}: {pct:3d}%")
                self.out.flush()
                if pct == 100:
                    self.out.write("\n")
        elif pct // 10 != self.shown // 10 or (pct == 100 and self.shown != 100):
            print(f"{self.label}: {pct}%", file=self.out, flush=True)
        self.shown = pct


def _session(bpy, args):
    """Load the avatar: (armature, mesh) on the empty scene `registered` made."""
    from ..blender.avatar import import_avatar
    armature, mesh, warnings = import_avatar(bpy.context, Path(args.avatar))
    if args.fps:
        bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = int(round(args.fps)), 1.0
        if abs(args.fps - round(args.fps)) > 1e-9:
            bpy.context.scene.render.fps_base = round(args.fps) / args.fps
    return armature, mesh, warnings


def registered(bpy, body):
    """Run body on an empty scene with the add-on registered; a ZZError goes on to the entry
    point's one-line report. The preferences stay (read_factory_settings would drop the
    extension repository the installed add-on lives in), and an add-on Blender has enabled
    already (the installed extension) is used as it is."""
    from .. import register, unregister
    from ..blender.registration import is_registered
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    ours = not is_registered()
    if ours:
        register()
    try:
        return body()
    finally:
        if ours:
            unregister()  # Blender 4.2's bpy module crashes at exit with classes still registered


def drive(session, source, armature, out, realtime=False, tick_rate=TICK_RATE, frames=None, on_tick=None,
          seconds=None):
    """Tick the session until the source finishes (or `frames` ticks, or `seconds` of wall time for a
    live source); returns wall seconds spent ticking."""
    total = len(source.recording) if source.recording is not None else 0
    progress = Progress("listen" if seconds else "play", out)
    tick, work = 0, 0.0
    clock = session.clock
    period = 1.0 / tick_rate
    next_tick = time.monotonic()
    deadline = None if seconds is None else next_tick + seconds
    while session.running and not source.finished:
        if frames is not None and tick >= frames:
            break
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            progress(1.0 - left / seconds)
        if realtime:
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        elif isinstance(clock, TickClock):
            clock.advance(period)
        t0 = time.perf_counter()
        session.tick()
        work += time.perf_counter() - t0
        if on_tick is not None:
            on_tick(tick)
        tick += 1
        if total:
            progress(source.stats.delivered / total)
    if realtime and not source.finished:
        session.tick()
    progress(1.0)
    return work


def play(bpy, args, out, armature, mesh):
    """Drive one armature from args.source; returns (session, recorded take path or None, wall work seconds)."""
    from ..blender.driver import AvatarDriver
    from ..session.live import DrivenAvatar, LiveSession
    from ..sources.factory import source_for_path
    from ..takes.format import TakeWriter
    live = is_live(args)
    clock = time.monotonic if args.realtime or live else TickClock()
    source = source_for_path(args.source, clock=clock, threaded=bool(args.realtime))
    session = LiveSession(source, clock=clock)
    driver = AvatarDriver(armature)
    session.add_avatar(DrivenAvatar(armature.name, pipeline(driver.skeleton, args), driver.apply))
    session.start()
    record = None
    if args.record or (live and (getattr(args, "bake", False) or getattr(args, "render", None))):
        record = Path(args.record) if args.record else live_take_path(args)
        record.parent.mkdir(parents=True, exist_ok=True)
        session.start_recording(TakeWriter(record, source.kind, meta={"name": record.stem,
                                                                      "source": str(args.source)},
                                           **source.take_layout))
    try:
        work = drive(session, source, armature, out, args.realtime or live, args.tick_rate, args.frames,
                     seconds=args.seconds if live else None)
    finally:
        session.stop()
    if live and session.stats.samples == 0:
        raise ZZError(f"no VMC frames arrived on {source.address} in {args.seconds:g} s: is the sender "
                      f"sending there (its address and port), and is it tracking?")
    return session, record, work


def capture(args, out):
    """Record a live VMC source for --seconds into a take (live_take_path); returns its path."""
    from ..session.live import LiveSession
    from ..sources.factory import source_for_path
    from ..takes.format import TakeWriter
    source = source_for_path(args.source)
    session = LiveSession(source)
    record = live_take_path(args)
    record.parent.mkdir(parents=True, exist_ok=True)
    session.start()
    session.start_recording(TakeWriter(record, source.kind, meta={"name": record.stem, "source": args.source},
                                       **source.take_layout))
    try:
        drive(session, source, None, out, True, TICK_RATE, seconds=args.seconds)
    finally:
        session.stop()
    if session.stats.recorded == 0:
        record.unlink()
        raise ZZError(f"no VMC frames arrived on {source.address} in {args.seconds:g} s: is the sender "
                      f"sending there (its address and port), and is it tracking?")
    print(f"recorded {record} ({session.stats.recorded} samples; vmc: {source.describe()})", file=out)
    return record


def is_live(args):
    """Whether the source is a VMC sender (vmc://HOST:PORT); it then needs --seconds."""
    from ..sources.vmc import is_vmc_address
    if not is_vmc_address(args.source):
        return False
    if not args.seconds or args.seconds <= 0:
        raise ZZError(f"{args.source} is a live VMC source: say how long to listen with --seconds N")
    return True


def live_take_path(args):
    """Where a live capture is recorded when no --record is given: beside the .blend, else here."""
    base = Path(args.blend).with_suffix("") if getattr(args, "blend", None) else Path("vmc_capture")
    path = base.with_name(base.name + time.strftime("_%Y%m%d_%H%M%S") + ".zztake")
    return path


def statistics(session, work):
    """The session's statistics as one line."""
    s = session.stats
    rate = s.applied / work if work > 0 else 0.0
    return (f"session: {s.ticks} ticks, {s.samples} samples, {s.applied} poses applied, "
            f"{s.recorded} recorded, work {rate:.0f} poses/s ({1000 * work / max(s.ticks, 1):.2f} ms/tick), "
            f"latency {s.latency_ms:.2f} ms, dropped {session.source.stats.dropped}"
            + (f"; vmc: {session.source.describe()}" if session.source.kind == "vmc" else "")
            + "".join(f"; {name}: turned away in {d.away} of {d.seen} samples" for name, d in session.facing()[:1]))


def render_preview(bpy, context, path, objects, armature, action=None, frames=PREVIEW_FRAMES):
    """Render a Workbench preview of the animated avatar: a video with FFmpeg (.mp4) or a PNG strip; returns the paths."""
    from ..blender.preview import frame_camera, setup_workbench
    scene = context.scene
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    setup_workbench(scene, PREVIEW_SIZE)
    frame_camera(context, objects)
    start, end = scene.frame_start, scene.frame_end
    if action is not None:
        lo, hi = (int(round(v)) for v in action.frame_range)
        step = max(1, (hi - lo + 1) // frames)
        scene.frame_start, scene.frame_end, scene.frame_step = lo, min(hi, lo + step * (frames - 1)), step
    else:
        scene.frame_start, scene.frame_end = 1, 1
    video = path.suffix.lower() == ".mp4" and bpy.app.build_options.codec_ffmpeg
    settings = scene.render.image_settings
    media = getattr(settings, "media_type", None)   # Blender 5: IMAGE or VIDEO
    fmt, fps, fps_base = settings.file_format, scene.render.fps, scene.render.fps_base
    try:
        if video:
            if media is not None:
                settings.media_type = "VIDEO"
            settings.file_format = "FFMPEG"
            scene.render.ffmpeg.format = "MPEG4"
            scene.render.ffmpeg.codec = "H264"
            scene.render.fps = max(1, int(round(scene.render.fps / scene.frame_step)))
            scene.render.fps_base = 1.0
            scene.render.filepath = str(path)
            bpy.ops.render.render(animation=True)
            return [path]
        stem = path.with_suffix("")
        if media is not None:
            settings.media_type = "IMAGE"
        settings.file_format = "PNG"
        scene.render.filepath = f"{stem}_####"
        bpy.ops.render.render(animation=True)
        return sorted(path.parent.glob(f"{stem.name}_[0-9][0-9][0-9][0-9].png"))
    finally:
        scene.frame_start, scene.frame_end, scene.frame_step = start, end, 1
        if media is not None:
            settings.media_type = media
        settings.file_format = fmt
        scene.render.fps, scene.render.fps_base = fps, fps_base


def run_play(args, out=sys.stdout):
    """The play subcommand; returns the exit status."""
    import bpy

    def body():
        armature, mesh, _ = _session(bpy, args)
        session, record, work = play(bpy, args, out, armature, mesh)
        print(statistics(session, work), file=out)
        if record is not None:
            print(f"recorded {record} ({session.stats.recorded} samples)", file=out)
        action = None
        if args.bake or args.render:
            from ..blender.bake import bake_take
            from ..blender.driver import armature_skeleton
            action = bake_take(armature, record or args.source, scene=bpy.context.scene,
                               solver=pipeline(armature_skeleton(armature), args), progress=Progress("bake", out))
            print(f"baked action '{action.name}': frames {action.frame_range[0]:.0f}..{action.frame_range[1]:.0f}",
                  file=out)
        if args.blend:
            Path(args.blend).parent.mkdir(parents=True, exist_ok=True)
            bpy.ops.wm.save_as_mainfile(filepath=str(Path(args.blend).resolve()))
            print(f"saved {args.blend}", file=out)
        if args.render:
            shown = render_preview(bpy, bpy.context, args.render, [mesh], armature, action, args.render_frames)
            print(f"rendered {len(shown)} file(s): {shown[0]}" + (f" ... {shown[-1].name}" if len(shown) > 1 else ""),
                  file=out)
        return 0

    return registered(bpy, body)


def run_bake(args, out=sys.stdout):
    """The bake subcommand; returns the exit status."""
    import bpy

    def body():
        from ..blender.bake import bake_take, export_action_bvh
        from ..blender.driver import armature_skeleton
        armature, mesh, _ = _session(bpy, args)
        source = capture(args, out) if is_live(args) else args.source
        t0 = time.perf_counter()
        action = bake_take(armature, source, scene=bpy.context.scene,
                           solver=pipeline(armature_skeleton(armature), args), zero_phase=args.zero_phase,
                           interpolation=args.interpolation, name=args.name, user_id=args.user,
                           progress=Progress("bake", out))
        took = time.perf_counter() - t0
        lo, hi = action.frame_range
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = int(lo), int(hi)
        print(f"baked action '{action.name}': frames {lo:.0f}..{hi:.0f} ({int(hi - lo) + 1} frames "
              f"x {len(armature.pose.bones)} bones) in {took:.2f} s", file=out)
        if args.bvh:
            count = export_action_bvh(armature, action, args.bvh, scene=scene)
            print(f"exported {args.bvh} ({count} frames)", file=out)
        blend = args.blend or str(Path(source).with_suffix(".blend").name)
        Path(blend).parent.mkdir(parents=True, exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=str(Path(blend).resolve()))
        print(f"saved {blend}", file=out)
        return 0

    return registered(bpy, body)
