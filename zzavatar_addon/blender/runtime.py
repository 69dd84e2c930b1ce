"""The one running live session in Blender: start, tick, stop, record, and nothing left behind.

Everything the session adds to Blender (draw callbacks, the load handler, the sensor
image) is added here and removed by `stop()`, which also runs on unregister and before
another file loads.
"""

import datetime
from pathlib import Path

import bpy
from bpy.app.handlers import persistent

from ..core.errors import ZZError
from ..session.live import DrivenAvatar, LiveSession
from ..session.settings import build_pipeline, pipeline_settings, update_pipeline
from . import overlay
from .rig_driver import driver_for

ADDON = __package__.rpartition(".")[0]
CALIBRATION_SAMPLES = 30      # the user's last second at 30 fps is their stance
MIN_CALIBRATION_SAMPLES = 5   # fewer: no user seen yet


class Runtime:
    """What a running session holds on the Blender side."""

    def __init__(self, session, drivers, scene):
        self.session = session
        self.drivers = drivers          # armature object name -> AvatarDriver
        self.scene_name = scene.name
        self.take_start_frame = None
        self.applied_settings = {}     # armature name -> the settings its pipeline was built with
        self.applied_blends = None     # the source's blend-shape values last set on shape keys


_runtime = None


def current():
    """The running Runtime, or None."""
    return _runtime


def make_source(settings, clock=None):
    """The pose source the scene's settings name."""
    import time

    from ..sources.factory import file_source, kinect_source, vmc_source
    clock = clock or time.monotonic
    if settings.source == "KINECT":
        return kinect_source(emulate=settings.emulate, clock=clock)
    if settings.source in ("VMC", "NIMATE"):
        host = settings.vmc_host.strip() or "127.0.0.1"
        host = f"[{host}]" if ":" in host else host
        if settings.source == "VMC":
            return vmc_source(f"vmc://{host}:{settings.vmc_port}", clock=clock)
        return vmc_source(f"nimate://{host}:{settings.nimate_port}", clock=clock)
    if not settings.source_path:
        raise ZZError("choose a file to play in the ZZavatar panel (Source > File)")
    return file_source(settings.source, bpy.path.abspath(settings.source_path), clock=clock,
                       speed=settings.speed, loop=settings.loop)


def driven_armatures(scene):
    """Armatures in the scene whose ZZavatar 'Driven' box is ticked."""
    return [o for o in scene.objects if o.type == "ARMATURE" and o.zzavatar.driven]


def start(context, source=None):
    """Start a session over the scene's driven avatars; raises ZZError with a clear message."""
    global _runtime
    if _runtime is not None:
        raise ZZError("a ZZavatar session is already running: stop it first")
    scene = context.scene
    armatures = driven_armatures(scene)
    if not armatures:
        raise ZZError("no avatar to drive: import one (File > Import > ZZavatar avatar) "
                      "or tick 'Driven' on an armature")
    source = source or make_source(scene.zzavatar)
    session = LiveSession(source, clock=source.clock)
    drivers = {}
    for obj in armatures:
        driver = driver_for(obj)
        driver.follow = obj.zzavatar.follow_position
        pipeline = build_pipeline(driver.skeleton, **pipeline_settings(obj.zzavatar))
        uid = obj.zzavatar.user_id
        avatar = DrivenAvatar(obj.name, pipeline, driver.apply, None if uid < 0 else uid)
        if hasattr(driver, "measure_source"):
            avatar.apply = _measuring(driver, avatar)
        session.add_avatar(avatar)
        drivers[obj.name] = driver
    session.start()
    if scene.zzavatar.vmc_send:
        from ..sources.vmc import parse_address
        from ..vmc.sender import SenderThread, VmcSender
        try:
            session.send_to(SenderThread(VmcSender(*parse_address(scene.zzavatar.vmc_send_to))))
        except ZZError:
            session.stop()
            raise
    _runtime = Runtime(session, drivers, scene)
    for obj in armatures:
        _runtime.applied_settings[obj.name] = (pipeline_settings(obj.zzavatar), obj.zzavatar.follow_position)
    if scene.zzavatar.active_avatar is None:
        scene.zzavatar.active_avatar = armatures[0]
    overlay.sync(scene, _runtime)
    return _runtime


def _measuring(driver, avatar):
    """A rig's apply that first takes the root motion's scale from the user's hip height in the samples seen."""
    def apply(pose):
        if not driver.source_measured and avatar.history:
            driver.measure_source([s.positions for s in avatar.history])
        driver.apply(pose)
    return apply


def tick(context):
    """One session tick; returns the number of poses applied."""
    if _runtime is None:
        return 0
    _poll_settings()
    applied = _runtime.session.tick()
    _apply_blends(_runtime)
    overlay.sync(context.scene, _runtime, redraw=False)
    overlay.update_sensor_image(_runtime, busy=applied > 0)
    return applied


def _apply_blends(rt):
    """The source's blend shapes (a VMC sender's, a take's) onto the avatars' shape keys of the
    same name (any case)."""
    blends = rt.session.source.blends
    if not blends or blends == rt.applied_blends:
        return
    rt.applied_blends = blends
    for name in rt.drivers:
        obj = bpy.data.objects.get(name)
        for child in obj.children if obj is not None else ():
            keys = child.data.shape_keys if child.type == "MESH" else None
            if keys is None:
                continue
            by_name = {k.name.lower(): k for k in keys.key_blocks}
            for name, value in blends.items():
                key = by_name.get(name.lower())
                if key is not None:
                    key.value = min(max(value, key.slider_min), key.slider_max)


def _poll_settings():
    """Apply avatar settings edited since the last tick (properties carry no update callbacks)."""
    for name, driver in _runtime.drivers.items():
        obj = bpy.data.objects.get(name)
        if obj is None or obj is not driver.obj:
            continue
        wanted = (pipeline_settings(obj.zzavatar), obj.zzavatar.follow_position)
        if wanted != _runtime.applied_settings.get(name):
            settings_changed(obj)


def stop(context=None):
    """Stop the session, close a take being recorded, restore or keep the pose, remove callbacks."""
    global _runtime
    overlay.remove_all()
    runtime, _runtime = _runtime, None
    if runtime is None:
        return None
    writer = runtime.session.stop_recording()
    runtime.session.stop()
    scene = bpy.data.scenes.get(runtime.scene_name)
    restore = scene is None or scene.zzavatar.on_stop == "REST"
    for name, driver in runtime.drivers.items():
        if bpy.data.objects.get(name) is driver.obj and restore:
            driver.rest_pose()
    if writer is not None and scene is not None:
        _list_take(scene, Path(writer.path), runtime.take_start_frame)
    return runtime


def settings_changed(obj):
    """An avatar's settings changed in the panel: apply them live, keeping the session's state."""
    if _runtime is None or obj.name not in _runtime.drivers:
        return
    settings = pipeline_settings(obj.zzavatar)
    for avatar in _runtime.session.avatars:
        if avatar.name == obj.name:
            update_pipeline(avatar.pipeline, **settings)
            _runtime.drivers[obj.name].follow = obj.zzavatar.follow_position
    _runtime.applied_settings[obj.name] = (settings, obj.zzavatar.follow_position)


def calibrate():
    """Take the user's current stance as the rest pose of every avatar (retargeting)."""
    from ..motion.pipeline import MotionPipeline
    from ..motion.retarget import Retargeter, calibrate as calibrate_samples
    if _runtime is None:
        raise ZZError("start the session first: calibration uses the live samples")
    done = 0
    for avatar in _runtime.session.avatars:
        samples = list(avatar.history)[-CALIBRATION_SAMPLES:]
        if len(samples) < MIN_CALIBRATION_SAMPLES:
            continue
        calibration = calibrate_samples(samples)
        skeleton = _runtime.drivers[avatar.name].skeleton
        avatar.pipeline.set_solver(Retargeter(skeleton, calibration))
        driver = _runtime.drivers[avatar.name]
        driver.origin = None
        if hasattr(driver, "translation_scale"):
            driver.translation_scale = 1.0      # the Retargeter scales the travel by leg lengths itself
            driver.source_measured = True
        done += 1
    if not done:
        raise ZZError("no user seen yet: stand in front of the sensor, then calibrate")
    return done


def takes_folder():
    """Where takes are written: the preference, else the extension's user folder."""
    prefs = bpy.context.preferences.addons.get(ADDON)
    chosen = prefs.preferences.takes_folder if prefs is not None else ""
    if chosen:
        folder = Path(bpy.path.abspath(chosen))
    else:
        try:
            folder = Path(bpy.utils.extension_path_user(ADDON, path="takes", create=True))
        except ValueError:  # not installed as an extension (a source checkout)
            folder = Path(bpy.utils.user_resource("DATAFILES", path="zzavatar/takes", create=True))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def start_recording(context, folder=None):
    """Record every raw sample from now on into a new take file; returns its path."""
    from ..takes.format import TakeWriter
    if _runtime is None:
        raise ZZError("start the session first: recording writes the live samples")
    folder = Path(folder) if folder else takes_folder()
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    path = folder / f"take_{stamp}.zztake"
    k = 1
    while path.exists():
        path = folder / f"take_{stamp}_{k}.zztake"
        k += 1
    scene = context.scene
    meta = {"scene": scene.name, "start_frame": scene.frame_current, "fps": scene.render.fps / scene.render.fps_base,
            "blend": bpy.data.filepath}
    source = _runtime.session.source
    writer = TakeWriter(path, source.kind, meta=meta, **source.take_layout)
    _runtime.session.start_recording(writer)
    _runtime.take_start_frame = scene.frame_current
    return path


def stop_recording(context):
    """Close the take; returns its path (listed in the scene's takes), or None."""
    if _runtime is None:
        return None
    writer = _runtime.session.stop_recording()
    if writer is None:
        return None
    path = Path(writer.path)
    _list_take(context.scene, path, _runtime.take_start_frame)
    return path


def _list_take(scene, path, start_frame):
    from ..takes.format import read_take
    take = read_take(path)
    item = next((t for t in scene.zzavatar.takes if Path(t.path) == path), None) or scene.zzavatar.takes.add()
    item.name, item.path = path.stem, str(path)
    item.samples, item.duration = len(take), take.duration
    item.start_frame = start_frame if start_frame is not None else take.header.get("meta", {}).get("start_frame", 1)
    scene.zzavatar.take_index = list(scene.zzavatar.takes).index(item)


@persistent
def _on_load_pre(*_args):
    stop()


def register_handlers():
    """Stop the session whenever another file loads."""
    if _on_load_pre not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister_handlers():
    """Stop the session and remove the handler."""
    stop()
    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)
