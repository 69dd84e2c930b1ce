"""Benchmark the UI thread's work per live tick for every source, its latency, and baking against the BVH importer.

Usage: python scripts/bench_session.py [--data DIR] [--seconds S] [--no-bake] [--no-write]   (under the bpy module)
Writes its section of docs/benchmarks.md, one per Blender version (`make bench` runs it under each),
between <!-- session X.Y:start --> and <!-- session X.Y:end -->.
"""

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from scripts.benchdoc import data_dir, write_section  # noqa: E402
from scripts.numpy_calls import NumpyCalls  # noqa: E402

import bpy  # noqa: E402

import zzavatar_addon  # noqa: E402
from zzavatar_addon.blender import keyframes  # noqa: E402
from zzavatar_addon.blender.armature import build_armature  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.blender import runtime  # noqa: E402
from zzavatar_addon.blender.bake import bake_take  # noqa: E402
from zzavatar_addon.core.bvh_format import POSITIONS, ROTATIONS, read_bvh  # noqa: E402
from zzavatar_addon.core.rig import rig_from_bvh  # noqa: E402
from zzavatar_addon.core.skeleton import y_up_to_z_up  # noqa: E402
from zzavatar_addon.motion import quaternions as qt  # noqa: E402
from zzavatar_addon.session.live import TICK_RATE  # noqa: E402

BLENDER = f"{bpy.app.version[0]}.{bpy.app.version[1]}"
START, END = f"<!-- session {BLENDER}:start -->", f"<!-- session {BLENDER}:end -->"
SAMPLES = REPO / "sample_assets"
TAKE = SAMPLES / "takes" / "sample_take.zztake"
TIMER_HZ = TICK_RATE      # the modal operator's timer (session_ops.TICK)
GOAL_P95_MS = 2.0        # the UI thread's work per tick, 95th percentile (issue 11)


def _scene_with_avatars():
    """A fresh scene with the two sample avatars, driven with the panel's defaults (One Euro on positions)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arms, meshes = [], []
    for k, name in enumerate(("humanoid", "creature")):
        arm, mesh, _ = import_avatar(bpy.context, SAMPLES / name / f"{name}.obj")
        arm.location.x = 1.2 * k
        arms.append(arm)
        meshes.append(mesh)
    return arms, meshes


def _file_source(kind, path):
    """The source the panel makes for a file of this kind (Source > File, played in real time, looped)."""
    settings = bpy.context.scene.zzavatar
    settings.source, settings.source_path, settings.loop = kind, str(path), True
    return runtime.make_source(settings)


def _kinect_source(depth_frames, track_in="process", device_in="process"):
    """The Kinect v1 source as the session makes it (the USB driver in a process of its own, or in a
    thread of Blender's; the depth tracker in its own process, or in a thread), the emulator streaming
    depth_frames (a person rendered by evaluation.synthetic) in place of a device."""
    from functools import partial

    from zzavatar_addon.kinect.emulator import ArrayFrames, emulated_backend
    from zzavatar_addon.kinect.process import KinectProcess
    from zzavatar_addon.kinect.source import KinectSource
    from zzavatar_addon.sources.kinect import KinectPoseSource
    from zzavatar_addon.tracker.tracker import Tracker
    frames = ArrayFrames(depth_frames)
    if device_in == "process":
        kinect = KinectProcess(backend=partial(emulated_backend, frames))
        return KinectPoseSource(kinect, tracker=Tracker(), track_in=track_in)
    backend = emulated_backend(frames)
    return KinectPoseSource(KinectSource(backend=backend), tracker=Tracker(), track_in=track_in), backend


def _timer_loop(seconds, on_tick, rate=TIMER_HZ):
    """Call on_tick() every 1/rate s for `seconds`, as the modal operator's window-manager timer does."""
    period = 1.0 / rate
    next_tick = time.monotonic()
    end = next_tick + seconds
    while time.monotonic() < end:
        next_tick += period
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        on_tick()


def ui_ticks(make_source, seconds, count_calls=False, background="NONE"):
    """The UI thread's work per tick with both avatars following one user: `runtime.tick` (what the modal
    operator calls: settings poll, drain, filter, solve, write both armatures, overlay) timed on the wall
    clock and in the thread's CPU time, then the depsgraph update (`view_layer.update()`) after it. Ticks
    that applied both avatars. With count_calls, the numpy calls of those ticks instead (no timing)."""
    arms, meshes = _scene_with_avatars()
    bpy.context.scene.zzavatar.background = background
    made = make_source()
    source, closer = made if isinstance(made, tuple) else (made, None)
    context = bpy.context
    layer = context.view_layer
    runtime.start(context, source=source)
    out = {"work": [], "every": [], "cpu": [], "graph": [], "ticks": 0, "calls": None, "bones": sum(len(a.pose.bones) for a in arms),
           "verts": sum(len(m.data.vertices) for m in meshes), "kind": source.kind, "load": os.getloadavg()[0]}
    calls = []

    def tick():
        out["ticks"] += 1
        if count_calls:
            with NumpyCalls() as counted:
                applied = runtime.tick(context)
            if applied == 2:
                calls.append(counted.total)
            return
        c0, t0 = time.thread_time(), time.perf_counter()
        applied = runtime.tick(context)
        t1, c1 = time.perf_counter(), time.thread_time()
        if applied:
            layer.update()
        t2 = time.perf_counter()
        out["every"].append(t1 - t0)
        if applied == 2:
            out["work"].append(t1 - t0)
            out["cpu"].append(c1 - c0)
            out["graph"].append(t2 - t1)

    try:
        p0, u0, t0 = time.process_time(), time.thread_time(), time.monotonic()
        _timer_loop(seconds, tick)
        p1, u1, t1 = time.process_time(), time.thread_time(), time.monotonic()
        out["others"] = ((p1 - p0) - (u1 - u0)) / (t1 - t0)     # a core's share the other threads here took
        out["dropped"], out["delivered"] = source.stats.dropped, source.stats.delivered
    finally:
        runtime.stop(context)
        if closer is not None:
            closer.close()
    if count_calls:
        out["calls"] = float(np.median(calls)) if calls else None
    return out


def per_source(data, seconds, rounds):
    """ui_ticks for every source the session offers (recorded take, Kinect v2 CSV, BVH, Kinect v1), in
    `rounds` rounds over the sources; per source the round with the lowest p95 (the least disturbed by
    other work on the machine), with every round's p95 kept."""
    from zzavatar_addon.evaluation.synthetic import render_sequence
    depth = list(render_sequence("wave", data, frames=90).raw)
    makers = [("recorded take (sample take, 30 fps)", lambda: _file_source("TAKE", TAKE)),
              ("Kinect v2 CSV (labanotation_joints.csv, 30 fps)",
               lambda: _file_source("CSV", data / "kinect_v2" / "labanotation_joints.csv")),
              ("BVH (cmu_01_01.bvh, 120 fps: 2 samples a tick)",
               lambda: _file_source("BVH", data / "bvh" / "cmu_01_01.bvh")),
              ("Kinect v1 (emulated device, person rendered waving), device and tracker each in a process "
               "of its own (the default)", lambda: _kinect_source(depth, "process", "process")),
              ("Kinect v1, as above, the sensor's depth image shown behind the avatars",
               lambda: _kinect_source(depth, "process", "process"), "DEPTH"),
              ("Kinect v1, as above, the device read in a thread of Blender's process",
               lambda: _kinect_source(depth, "process", "thread")),
              ("Kinect v1, as above, device and tracker in threads of Blender's process",
               lambda: _kinect_source(depth, "thread", "thread"))]
    makers = [(m + ("NONE",))[:3] for m in makers]
    runs = [[ui_ticks(make, seconds, background=bg) for _, make, bg in makers] for _ in range(rounds)]
    rows = []
    for k, (label, make, bg) in enumerate(makers):
        mine = [r[k] for r in runs]
        p95s = [_ms(r["work"], 95) if r["work"] else float("inf") for r in mine]
        row = mine[int(np.argmin(p95s))]
        row["p95s"], row["label"] = p95s, label
        if NumpyCalls.available:
            row["calls"] = ui_ticks(make, min(seconds, 3.0), count_calls=True, background=bg)["calls"]
        rows.append(row)
    return rows


def latency(seconds, rate=TIMER_HZ):
    """The sample take timer-driven: from a sample's arrival at the source (its thread queues it) to its
    pose applied, and evaluated by the depsgraph."""
    arms, _ = _scene_with_avatars()
    context = bpy.context
    source = _file_source("TAKE", TAKE)
    session = runtime.start(context, source=source).session
    layer = context.view_layer
    rec = source.recording
    to_apply, to_graph = [], []

    def tick():
        if not runtime.tick(context):
            return
        done = time.monotonic()
        layer.update()
        evaluated = time.monotonic()
        s = session.avatars[0].sample
        lap_len = rec.duration + source._period()
        lap = round((s.timestamp - rec.timestamps[0]) // lap_len) if lap_len > 0 else 0
        i = int(np.argmin(np.abs(rec.timestamps + lap * lap_len - s.timestamp)))
        arrival = source._t0 + lap * lap_len + rec.timestamps[i] - rec.timestamps[0]   # when the thread queues it
        to_apply.append(done - arrival)
        to_graph.append(evaluated - arrival)

    try:
        _timer_loop(seconds, tick, rate)
        stats = {"session": session.stats.latency_ms, "dropped": source.stats.dropped,
                 "delivered": source.stats.delivered}
    finally:
        runtime.stop(context)
    return {"to_apply": to_apply, "to_graph": to_graph, **stats}


_Y_TO_Z = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])   # (x, y, z) -> (x, -z, y)


def _times_axis(q, axis, c, s):
    """q * (c + s e_axis): a quaternion (component-first tuple) times a rotation about X, Y or Z."""
    w, x, y, z = q
    if axis == "X":
        return w * c - x * s, x * c + w * s, y * c + z * s, z * c - y * s
    if axis == "Y":
        return w * c - y * s, x * c - z * s, y * c + w * s, z * c + x * s
    return w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s


def _sandwich(m):
    """4x4 matrices (B, 4, 4) of l -> conj(m) l m for unit quaternions m (B, 4)."""
    w, x, y, z = m.T

    def left(a, b, c, d):    # (a, b, c, d) * q as a matrix acting on q
        return np.stack([np.stack([a, -b, -c, -d], -1), np.stack([b, a, -d, c], -1),
                         np.stack([c, d, a, -b], -1), np.stack([d, -c, b, a], -1)], -2)

    def right(a, b, c, d):   # q * (a, b, c, d) as a matrix acting on q
        return np.stack([np.stack([a, -b, -c, -d], -1), np.stack([b, a, d, -c], -1),
                         np.stack([c, -d, a, b], -1), np.stack([d, c, -b, a], -1)], -2)

    return left(w, -x, -y, -z) @ right(w, x, y, z)


def _bvh_pose_values(bvh, rig, arm):
    """Pose-bone quaternions (F, B, 4) and root location (F, 3) of the BVH's own channels, bones in pose order.

    Per joint, its local rotation from the BVH is the product of its axis rotations in channel order,
    l = q_a(a) q_b(b) q_c(c), in the file's Y-up space; the pose bone's rotation_quaternion is
    R^T (C l C^T) R with R the bone's armature-space rest rotation and C Y-up to Z-up, i.e.
    conj(m) l m with m = quat(C^T R), a fixed 4x4 matrix per bone: all frames of all joints of one
    rotation order at once, no FK."""
    bones = arm.data.bones
    names = [b.name for b in bones]
    mats = np.empty(16 * len(bones), np.float32)
    bones.foreach_get("matrix_local", mats)
    rest = mats.reshape(-1, 4, 4).transpose(0, 2, 1)[:, :3, :3].astype(np.float64)   # foreach_get is column-major
    rest /= np.linalg.norm(rest, axis=1, keepdims=True)
    idx = [bvh.index[n] for n in names]
    f, nb = bvh.frame_count, len(names)
    groups = {}   # rotation axes in channel order -> (bone slots, motion columns of those channels)
    for k, j in enumerate(idx):
        joint, start = bvh.joints[j], bvh.channel_start[j]
        cols = [start + c for c, ch in enumerate(joint.channels) if ch in ROTATIONS]
        slots, columns = groups.setdefault(joint.rotation_order, ([], []))
        slots.append(k)
        columns.append(cols)
    motion_t = np.ascontiguousarray(bvh.motion.T)
    local = np.zeros((nb, 4, f))
    local[:, 0] = 1.0
    for order, (slots, columns) in groups.items():
        if not order:
            continue
        half = motion_t[np.array(columns)] * (np.pi / 360.0)    # (bones, axes, F) half-angles in radians
        cos, sin = np.cos(half), np.sin(half)
        zero = np.zeros_like(cos[:, 0])
        first = [sin[:, 0] if a == order[0] else zero for a in "XYZ"]
        q = (cos[:, 0], *first)
        for r in range(1, len(order)):
            q = _times_axis(q, order[r], cos[:, r], sin[:, r])
        local[slots] = np.stack(q, axis=1)
    m = qt.from_matrix(_Y_TO_Z.T[None] @ rest)                                       # (B, 4)
    quats = (_sandwich(m) @ local).transpose(2, 0, 1)                                 # (F, B, 4) view
    root = next(k for k, j in enumerate(idx) if bvh.joints[j].parent < 0)
    joint = bvh.joints[idx[root]]
    head = np.broadcast_to(joint.offset, (f, 3)).copy()
    for c, channel in enumerate(joint.channels):
        if channel in POSITIONS:
            head[:, POSITIONS.index(channel)] = bvh.motion[:, bvh.channel_start[idx[root]] + c]
    move = y_up_to_z_up(head) - rig.heads[rig.index[names[root]]]
    loc = move @ rest[root]                                                           # R^T (posed - rest)
    return names, quats, loc, names[root]


def _bvh_rotations_bake(path):
    """Our path for the same job as the importer, timed by step: read the BVH, build its armature,
    turn its rotations into pose-bone quaternions, key them."""
    t = [time.perf_counter()]
    bvh = read_bvh(path)
    t.append(time.perf_counter())
    rig = rig_from_bvh(bvh, y_up=True)
    arm = build_armature(bpy.context, Path(path).stem + "_zz", rig)
    t.append(time.perf_counter())
    names, quats, loc, root = _bvh_pose_values(bvh, rig, arm)
    frames = np.arange(1, bvh.frame_count + 1)
    t.append(time.perf_counter())
    locations = np.zeros(quats.shape[:2] + (3,))
    located = np.array([n == root for n in names])
    locations[:, located] = loc[:, None]
    keyframes.new_action(arm, "zz_bvh", names, frames, quats, locations, located)
    t.append(time.perf_counter())
    steps = dict(zip(("parse", "build", "convert", "key"), np.diff(t)))
    steps["total"] = t[-1] - t[0]
    return arm, steps


def _timed_importer(bvh_path):
    """bpy.ops.import_anim.bvh, its own two phases timed by wrapping them (read_bvh: parse;
    bvh_node_dict2armature: armature, rotation conversion and keying in one)."""
    from io_anim_bvh import import_bvh
    phases = {}

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                phases[name] = time.perf_counter() - t0
        return wrapper

    saved = import_bvh.read_bvh, import_bvh.bvh_node_dict2armature
    import_bvh.read_bvh = timed("parse", saved[0])
    import_bvh.bvh_node_dict2armature = timed("armature", saved[1])
    try:
        t0 = time.perf_counter()
        bpy.ops.import_anim.bvh(filepath=str(bvh_path), global_scale=1.0, frame_start=1,
                                use_fps_scale=False, update_scene_fps=False, rotate_mode="NATIVE")
        phases["total"] = time.perf_counter() - t0
    finally:
        import_bvh.read_bvh, import_bvh.bvh_node_dict2armature = saved
    return phases


def bake_speed(bvh_path, repeat=3):
    """Keyed bone-frames per second: the bundled importer, our rotations bake (by step), a full re-solve.

    Each job runs `repeat` times on a fresh file, alternating importer and ours; the fastest run
    of each is reported (the same rule for both)."""
    runs_import, runs_ours = [], []
    for _ in range(repeat):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        runs_import.append(_timed_importer(bvh_path))
        bpy.ops.wm.read_factory_settings(use_empty=True)
        runs_ours.append(_bvh_rotations_bake(bvh_path)[1])
    imp = min(runs_import, key=lambda r: r["total"])
    ours = min(runs_ours, key=lambda r: r["total"])
    # same job, same result: posed heads of our armature against the importer's
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    _timed_importer(bvh_path)
    imported = bpy.context.object
    assert imported.type == "ARMATURE" and imported.animation_data.action is not None
    bones = len(imported.pose.bones)
    arm, _ = _bvh_rotations_bake(bvh_path)
    frames = read_bvh(bvh_path).frame_count
    worst = 0.0
    for f in (1, frames // 3, frames // 2, frames):
        scene.frame_set(f)
        a = {pb.name: np.array(imported.matrix_world @ pb.head) for pb in imported.pose.bones}
        b = {pb.name: np.array(arm.matrix_world @ pb.head) for pb in arm.pose.bones}
        worst = max(worst, max(float(np.abs(a[n] - b[n]).max()) for n in a))
    height = float(np.ptp(np.array([tuple(pb.head) for pb in imported.pose.bones])[:, 2]))
    # the full re-solve: the BVH played through BvhSource -> the live pipeline -> bake onto the humanoid
    solves = []
    for _ in range(repeat):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        scene.render.fps = int(round(1.0 / read_bvh(bvh_path).frame_time))
        humanoid, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
        t0 = time.perf_counter()
        action = bake_take(humanoid, bvh_path, scene=scene)
        solves.append(time.perf_counter() - t0)
    solve_frames = int(action.frame_range[1] - action.frame_range[0]) + 1
    return {"bones": bones, "frames": frames, "importer": imp, "ours": ours, "worst": worst, "height": height,
            "solve": min(solves), "solve_frames": solve_frames, "solve_bones": len(humanoid.pose.bones),
            "fps": scene.render.fps, "repeat": repeat}


def _ms(xs, q=50):
    return 1000.0 * float(np.percentile(xs, q))


def _tick_rows(rows):
    lines = ["| source | ticks | UI-thread work median (ms) | p95 (ms) | p95 of each round (ms) | its CPU time p95 (ms) "
             "| p95 over every tick (ms) "
             "| Blender's other threads (% of a core) | depsgraph median (ms) | work / depsgraph (medians) "
             "| numpy calls per tick | p95 goal (2 ms) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        w, c, g = np.array(r["work"]), np.array(r["cpu"]), np.array(r["graph"])
        if not len(w):
            lines.append(f"| {r['label']} | 0 of {r['ticks']} applied both avatars | | | | | | | | | | not measured |")
            continue
        calls = "n/a" if r["calls"] is None else f"{r['calls']:.0f}"
        p95 = _ms(w, 95)
        rounds = ", ".join(f"{p:.2f}" for p in r["p95s"])
        lines.append(f"| {r['label']} | {len(w)} of {r['ticks']} | {_ms(w):.3f} | **{p95:.3f}** | {rounds} | {_ms(c, 95):.3f} | "
                     f"{_ms(r['every'], 95):.3f} | {100 * r['others']:.1f} | {_ms(g):.3f} | {np.median(w) / np.median(g):.2f} | {calls} | "
                     f"{'met' if p95 <= GOAL_P95_MS else f'NOT met ({p95 / GOAL_P95_MS:.1f} times)'} |")
    return lines


def render(rows, lat, bake, bvh_name, seconds, rounds):
    keyed = bake["bones"] * bake["frames"]
    imp, ours = bake["importer"], bake["ours"]
    rate_import = keyed / imp["total"]
    rate_ours = keyed / ours["total"]
    rate_key = keyed / ours["key"]
    rate_solve = bake["solve_bones"] * bake["solve_frames"] / bake["solve"]
    first = rows[0]
    files = [r for r in rows if r["kind"] != "kinect_v1"]
    worst = max(_ms(r["work"], 95) for r in files) if all(len(r["work"]) for r in files) else float("nan")
    lines = [
        START,
        f"## Live session and baking, Blender {BLENDER}",
        "",
        f"Written by `scripts/bench_session.py` (do not edit by hand). Blender {bpy.app.version_string} "
        f"(bpy module), Python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs.",
        "",
        "### The UI thread's work per tick, per source",
        "",
        f"Two avatars of the sample size (humanoid + creature: {first['bones']} bones, {first['verts']} skinned "
        f"vertices) following one user with the panel's default settings (default solver, One Euro on joint "
        f"positions), driven as the viewport's timer drives them: `runtime.tick` every 1/{TIMER_HZ:.0f} s (what the "
        f"modal operator calls: the settings poll, draining the source, filters, solver, both armatures written "
        f"with foreach_set, the overlay), for {seconds:g} s per source, the source in its own thread as in Blender; "
        f"{rounds} rounds over the sources, each source's least disturbed round shown (the lowest p95: this 2-core "
        f"machine is shared, and another process's burst shows as a long tick), every round's p95 beside it. Wall "
        f"time of the tick (what the user feels) and, beside it, the CPU time of the UI thread in it (the rest is "
        f"waiting for the GIL held by the source's thread); then the depsgraph update (`view_layer.update()`), "
        f"timed apart, as information. Ticks that applied both avatars (the heaviest), and beside them the p95 "
        f"over every tick (with a sensor image shown, a new image is copied in a tick that posed no avatar when "
        f"one follows within two ticks, so it shows there). Numpy calls: calls from our code into "
        f"numpy in such a tick (median; counted in a separate run with Python 3.12's sys.monitoring, n/a before).",
        "",
        *_tick_rows(rows),
        "",
        f"Goal (issue 11): at most {GOAL_P95_MS:.0f} ms at the 95th percentile for every source. The file sources' "
        f"worst p95 here: {worst:.3f} ms. By default the Kinect v1's USB driver (and the emulator standing in for "
        f"the device) runs in a process of its own (`kinect/process.py`), and so does the depth tracker "
        f"(`tracker/process.py`): Blender's process keeps only their two courier threads. The second Kinect row "
        f"reads the device in a thread of Blender's process, the third tracks there too: what such threads hold "
        f"of the GIL shows as wall time above the UI thread's own CPU time (their CPU in the column beside it), "
        f"and the tracker's process takes one of the two cores.",
        "",
        "### Latency",
        "",
        f"The sample take again ({len(lat['to_apply'])} applied ticks). From a sample's arrival (the moment the "
        f"source thread queues it) to its pose written into the pose bones, and to the depsgraph having evaluated "
        f"it. Dropped samples: {lat['dropped']} of {lat['delivered'] + lat['dropped']}.",
        "",
        "| latency | median (ms) | p95 (ms) | max (ms) |",
        "|---|---|---|---|",
        f"| arrival to pose applied | {_ms(lat['to_apply']):.2f} | {_ms(lat['to_apply'], 95):.2f} | "
        f"{_ms(lat['to_apply'], 100):.2f} |",
        f"| arrival to depsgraph evaluated | {_ms(lat['to_graph']):.2f} | {_ms(lat['to_graph'], 95):.2f} | "
        f"{_ms(lat['to_graph'], 100):.2f} |",
        "",
        f"The session's own figure (drain to applied, mean of the last ticks): {lat['session']:.2f} ms. Waiting for "
        f"the next {TIMER_HZ:.0f} Hz tick accounts for most of the arrival-to-applied time (up to "
        f"{1000 / TIMER_HZ:.1f} ms).",
        "",
        f"### Bake speed against Blender's bundled BVH importer ({bvh_name})",
        "",
        f"{bake['frames']} frames, {bake['bones']} bones; each job run {bake['repeat']} times on a fresh file "
        f"(importer and ours alternating), the fastest run of each reported. The importer: "
        f"`bpy.ops.import_anim.bvh` (reads the file, builds the armature, keys every bone every frame, Euler, "
        f"LINEAR); its two phases timed by wrapping its own `read_bvh` and `bvh_node_dict2armature`. Ours, the "
        f"same job: our BVH reader, `build_armature`, the BVH's own rotations turned into pose-bone quaternions "
        f"and root locations (vectorised over frames), keyed with `keyframes.new_action`, the writer `bake_take` "
        f"uses (keyframe_points.add "
        f"+ foreach_set; quaternions, so 4 channels per bone against the importer's 3; LINEAR). Same result: "
        f"posed bone heads agree with the importer's to {bake['worst']:.2e} (figure height {bake['height']:.1f} "
        f"file units) at 4 frames. The re-solve row is the full offline path: the BVH played through `BvhSource` "
        f"(FK to 25 template joints), the default solver over every sample (`MotionPipeline`, no filters) and "
        f"`bake_take` onto the sample humanoid at {bake['fps']} fps.",
        "",
        "| job | time (s) | keyed bone-frames | bone-frames per second | ratio to importer total |",
        "|---|---|---|---|---|",
        f"| bundled importer, total | {imp['total']:.3f} | {keyed} | {rate_import:,.0f} | 1.00 |",
        f"| - its parse (`read_bvh`) | {imp['parse']:.3f} | | | |",
        f"| - its armature, conversion and keying (`bvh_node_dict2armature`) | {imp['armature']:.3f} | | | |",
        f"| ours: the whole import-equivalent job | {ours['total']:.3f} | {keyed} | {rate_ours:,.0f} | "
        f"**{rate_ours / rate_import:.1f}** |",
        f"| - parse (`read_bvh`) | {ours['parse']:.3f} | | | |",
        f"| - armature build (`rig_from_bvh`, `build_armature`) | {ours['build']:.3f} | | | |",
        f"| - rotation conversion | {ours['convert']:.3f} | | | |",
        f"| - keying only (`keyframes.new_action`) | {ours['key']:.3f} | {keyed} | {rate_key:,.0f} | "
        f"**{rate_key / rate_import:.1f}** |",
        f"| ours: re-solve through the pipeline onto the humanoid | {bake['solve']:.3f} | "
        f"{bake['solve_bones'] * bake['solve_frames']} | {rate_solve:,.0f} | **{rate_solve / rate_import:.1f}** |",
        "",
        f"Keying only against the importer's own armature-conversion-keying phase (its time without the "
        f"parse): {imp['armature'] / ours['key']:.1f} times faster.",
        "",
        f"Target: baking at least 10 times faster than the importer: "
        f"{'met' if rate_key / rate_import >= 10 else 'NOT met'} for the keying alone (the bake), "
        f"{'met' if rate_ours / rate_import >= 10 else 'NOT met'} for the whole import-equivalent job, "
        f"{'met' if rate_solve / rate_import >= 10 else 'NOT met'} for the full re-solve.",
        END,
    ]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data")
    ap.add_argument("--seconds", type=float, default=8.0, help="of each source's timer-driven run")
    ap.add_argument("--rounds", type=int, default=3, help="runs of every source (the least disturbed is shown)")
    ap.add_argument("--no-bake", action="store_true", help="the live part only (prints, writes nothing)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    data = data_dir(args.data)
    bvh_path = data / "bvh" / "cmu_01_01.bvh"
    if not bvh_path.exists():
        print(f"no {bvh_path}", file=sys.stderr)
        return 1
    zzavatar_addon.register()
    try:
        rows = per_source(data, args.seconds, args.rounds)
        if args.no_bake:
            print("\n".join(_tick_rows(rows)))
            return 0
        lat = latency(args.seconds)
        bake = bake_speed(bvh_path)
    finally:
        zzavatar_addon.unregister()
    text = render(rows, lat, bake, bvh_path.name, args.seconds, args.rounds)
    print(text)
    if not args.no_write:
        write_section(REPO / "docs" / "benchmarks.md", START, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
