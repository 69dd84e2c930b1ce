"""Benchmark the depth tracker on real Kinect v1 frames and on synthetic sequences; write docs/benchmarks.md.

    python scripts/bench_tracker.py [--only real,walk,...] [--frames N] [--no-write] [--save DIR]

Real frames (../shared/data/depth_real and kinect_v1/*.pcd), each from a cold start (a fresh
tracker fed the frame repeatedly): frames to the first skeleton, and the check a depth image
alone supports (evaluation/real_depth.py): head, shoulders, elbows and hands on or just behind
the person's surface, the head near the silhouette's top, shoulders on their sides and 0.22 to
0.50 m apart, upper arms 0.18 to 0.42 m, forearm plus hand 0.15 to 0.50 m, nothing taken from
a person behind; the legs of head-to-waist views not tracked.

Synthetic sequences (evaluation/synthetic.py): CMU motions retargeted onto the template drive
the sample humanoid mesh, rendered to 640x480 Kinect v1 raw disparity, fed at 320x240 from a
cold start (no T-pose anywhere): MPJPE over the 15 OpenNI joints and all 25 (joints in the
picture), frames tracked, frame of the first skeleton; one person close (legs out of view),
two and three people touching. Frames per second of Tracker.process on this machine.

The UI thread while the tracker works: the emulated Kinect streams a sequence at 30 fps
through the USB driver; the tracker runs in its worker thread; the main thread calls the
source's refresh() on a 60 Hz timer, as the viewport's modal timer does. Needs ../shared/data."""

import argparse
import os
import platform
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from zzavatar_addon.tracker.process import ONE_BLAS_THREAD  # noqa: E402  (loads no numpy)

# The tracker's own process runs numpy's BLAS on one thread; so does this benchmark unless told
# otherwise (set before numpy is imported)
BLAS_THREADS = "default" if "--blas-threads=default" in sys.argv else "1"
if BLAS_THREADS == "1":
    os.environ.update(ONE_BLAS_THREAD)

from scripts.benchdoc import data_dir, write_section  # noqa: E402

import numpy as np  # noqa: E402

from zzavatar_addon.core.skeleton import INDEX  # noqa: E402
from zzavatar_addon.evaluation import synthetic  # noqa: E402
from zzavatar_addon.evaluation.real_depth import check, legs_check, person_points, read_depth  # noqa: E402
from zzavatar_addon.evaluation.noting import NotingTracker  # noqa: E402
from zzavatar_addon.evaluation.score import run  # noqa: E402
from zzavatar_addon.tracker.camera import default_camera  # noqa: E402
from zzavatar_addon.tracker.frames import to_metres  # noqa: E402
from zzavatar_addon.tracker.tracker import Tracker  # noqa: E402

START, END = "<!-- tracker:start -->", "<!-- tracker:end -->"
SEQUENCES = ("walk", "wave", "jacks", "jumps", "upper", "two", "three", "leave",
             "two-1", "two-2", "two-3", "three-1", "three-2", "three-3", "room")
# the touching scenes again with other sensor noise and spacing: (seed, centres apart m)
VARIANTS = {"1": (1, 0.5), "2": (2, 0.45), "3": (3, 0.55)}
PASSES = 3                # each timed this many times, the best kept
COLD = 5                  # frames a real frame is fed from a cold start
SPEED_FRAMES = 40         # frames timed per real frame after the cold start
LEARNT = 70               # frames after which a still room is background (scene.learn: 60)
CHECKED = ("HEAD", "SHOULDER_LEFT", "SHOULDER_RIGHT", "ELBOW_LEFT", "ELBOW_RIGHT", "HAND_LEFT",
           "HAND_RIGHT")


def real_frames(data):
    """(name, path) of every real depth frame of people in the shared data: any file under
    depth_real/ that read_depth reads (raw millimetre frames, fakenect PGM, PCD), and the
    PCD clouds of kinect_v1/."""
    paths = sorted(p for p in (data / "depth_real").rglob("*") if p.is_file() and not p.name.startswith("."))
    paths += sorted((data / "kinect_v1").glob("*.pcd"))
    out = []
    for p in paths:
        try:
            read_depth(p)
        except Exception as exc:          # a README or a colour image beside the frames
            print(f"skipped {p.relative_to(data)}: {exc}", file=sys.stderr)
            continue
        out.append((str(p.relative_to(data)), p))
    return out


def bench_real(path):
    depth, unit = read_depth(path)
    frame = depth[::2, ::2]
    fps = fps_learnt = 0.0
    for _ in range(PASSES):                 # the best pass's frame rates (the skeletons are the same)
        tr = Tracker()
        first, out = None, []
        for k in range(COLD):
            out = tr.process(frame, unit, k / 30)
            if out and first is None:
                first = k
        t = time.perf_counter()
        for k in range(COLD, COLD + SPEED_FRAMES):
            tr.process(frame, unit, k / 30)
        fps = max(fps, SPEED_FRAMES / (time.perf_counter() - t))
        # the same frame on: once the background learner has taken the still room (a real
        # room's walls and furniture, in the PCL cloud), only the people are left to analyse
        for k in range(COLD + SPEED_FRAMES, LEARNT):
            tr.process(frame, unit, k / 30)
        t = time.perf_counter()
        for k in range(LEARNT, LEARNT + SPEED_FRAMES):
            later = tr.process(frame, unit, k / 30)
        fps_learnt = max(fps_learnt, SPEED_FRAMES / (time.perf_counter() - t))
    res = {"first": first, "users": len(out), "users later": len(later), "fps": fps,
           "fps learnt": fps_learnt, "unit": unit}
    if out:
        cam = default_camera()
        points = person_points(to_metres(depth, unit), cam)
        # every user of the frame is checked (a room with several people); the nearest in detail
        checks = [(check(s, points, cam.subsampled(2)), legs_check(s, points, cam)) for s in out]
        res["check"], res["legs"] = checks[0]
        res["states"] = {n: int(out[0].states[INDEX[n]]) for n in CHECKED}
        res["passing"] = sum(_passes(*c) for c in checks)
    return res


def _passes(checked, legs):
    return all(v[0] for v in checked.values()) and legs[0]


def make_sequence(name, data, frames):
    if name == "upper":
        return synthetic.upper_body(data, frames=frames)
    if name in ("two", "three"):
        return synthetic.touching(data, 2 if name == "two" else 3, frames=frames)
    if name == "room":
        return synthetic.room(data, frames=frames)
    if name.startswith(("two-", "three-")):
        kind, variant = name.split("-")
        seed, apart = VARIANTS[variant]
        seq = synthetic.touching(data, 2 if kind == "two" else 3, frames=frames, seed=seed, apart=apart)
        seq.name = f"{seq.name} (seed {seed}, {apart} m)"
        seq.info["note"] = f"as {kind}, sensor noise seed {seed}, centres {apart} m apart"
        return seq
    return synthetic.render_sequence(name, data, frames=frames)


def in_view(seq):
    """(F, P, 25) joints projecting inside the picture."""
    cam = seq.camera
    truth = seq.truth if seq.truth.ndim == 4 else seq.truth[:, None]
    uv = cam.project(truth)
    return (uv[..., 0] >= 0) & (uv[..., 0] < cam.width) & (uv[..., 1] >= 0) & (uv[..., 1] < cam.height)


def bench_sequence(seq, passes=None):
    inside = in_view(seq)
    # frames count for a person when at least their head and torso are in view; the joints
    # out of the picture (the legs of a close view) are left out of the error
    visible = inside[..., INDEX["HEAD"]] & inside[..., INDEX["TORSO"]]
    results = run(seq, visible=visible, joints=inside)
    # the same frames tracked again from a cold start give the same skeletons; the frame rate
    # is the best pass's (this shared machine's speed wanders by a third within minutes)
    for _ in range((PASSES if passes is None else passes) - 1):
        fps = run(seq, visible=visible, joints=inside)[0]["fps"]
        for r in results:
            r["fps"] = max(r["fps"], fps)
    return results


def ui_thread(data, track_in, seconds=10.0, rate=60.0):
    """Median and p95 ms of the source's refresh() on the UI thread at `rate` Hz while the
    emulated Kinect streams the walk at 30 fps and the tracker works in its process or thread."""
    from zzavatar_addon.kinect.emulator import ArrayFrames, EmulatedBackend, EmulatedKinect
    from zzavatar_addon.kinect.source import KinectSource
    from zzavatar_addon.sources.kinect import KinectPoseSource
    seq = synthetic.render_sequence("walk", data, frames=60)
    backend = EmulatedBackend(EmulatedKinect(ArrayFrames(list(seq.raw))))
    tracker = NotingTracker()
    source = KinectPoseSource(KinectSource(backend=backend, video=False), tracker=tracker, track_in=track_in)
    main = threading.get_ident()
    source.start()
    ticks, cpu, samples = [], [], 0
    try:
        t0 = time.perf_counter()
        nxt = t0
        while time.perf_counter() - t0 < seconds:
            c, a = time.thread_time(), time.perf_counter()
            samples += len(source.refresh())
            ticks.append(time.perf_counter() - a)
            cpu.append(time.thread_time() - c)
            nxt += 1.0 / rate
            time.sleep(max(0.0, nxt - time.perf_counter()))
        elapsed = time.perf_counter() - t0
    finally:
        source.stop()
        backend.close()
    ms = np.array(ticks) * 1000
    return {"track_in": track_in, "median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)),
            "p99": float(np.percentile(ms, 99)), "cpu p95": float(np.percentile(cpu, 95)) * 1000,
            "ticks": len(ms), "tracked fps": source.frames_tracked / elapsed,
            "frames seen": source.frames_seen, "dropped": source.worker.dropped,
            "on the UI thread": sum(t == main for t in tracker.calls), "fell back": getattr(source.worker, "in_process", ""),
            "in this process": len(tracker.calls), "samples": samples}


def render(real, synth, ui, note):
    lines = ["## Depth tracker (issue 12)", "", note, "", "### Real Kinect v1 frames (cold start, fed the frame "
             f"{COLD} times)", "",
             "| frame | unit | first skeleton | users | head | shoulders L/R | elbows L/R | hands L/R | "
             "shoulder width, upper arms, forearms (m) | legs | check | users passing it | fps (320x240), "
             f"frames {COLD}-{COLD + SPEED_FRAMES} | fps once the still room is learnt (frames {LEARNT}-"
             f"{LEARNT + SPEED_FRAMES}) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in real:
        if not r["users"]:
            lines.append(f"| {name} | {r['unit']} | none | 0 | | | | | | | FAIL | 0 | {r['fps']:.0f} | "
                         f"{r['fps learnt']:.0f} |")
            continue
        c, st = r["check"], r["states"]

        def cell(*joints):
            return " / ".join(("out of view" if c[j][1] is None else f"{c[j][1] * 100:.0f} cm")
                              + f" ({st[j]})" + ("" if c[j][0] else " **x**") for j in joints)
        lengths = ", ".join(f"{c[k][1]:.2f}" + ("" if c[k][0] else " **x**") for k in (
            "shoulder width", "upper arm left", "upper arm right", "forearm and hand left",
            "forearm and hand right"))
        ok = _passes(c, r["legs"])
        lines.append(f"| {name} | {r['unit']} | frame {r['first']} | {r['users']} | {cell('HEAD')} | "
                     f"{cell('SHOULDER_LEFT', 'SHOULDER_RIGHT')} | {cell('ELBOW_LEFT', 'ELBOW_RIGHT')} | "
                     f"{cell('HAND_LEFT', 'HAND_RIGHT')} | {lengths} | {r['legs'][1]}{'' if r['legs'][0] else ' **x**'} | "
                     f"{'pass' if ok else 'FAIL'} | {r['passing']} of {r['users']} | {r['fps']:.0f} | {r['fps learnt']:.0f}"
                     + ("" if r["users later"] == r["users"] else f" (**{r['users later']} users then**)") + " |")
    lines += ["", "Distances are from each joint to the nearest point of the person (limits: hands 8 cm, "
              "shoulders and elbows 12 cm, head 14 cm); the joint's state follows in brackets (2 tracked, "
              "1 inferred, 0 not tracked); a joint out of the picture must be reported not tracked. "
              "Legs: knees, ankles and feet out of the picture (an upper-body view) must be reported not "
              "tracked, and those reported tracked must lie within 12 cm of the person's points (a "
              "full-body view). The detail is the nearest user's; users passing it counts every user of "
              "the frame. "
              f"The check and the users are those of frame {COLD - 1} of the cold start. Frames per second first while "
              "everything in view is analysed, then once the background learner (pixels still for 60 "
              "frames, 2 s, away from every person) has taken the room: the six Skeltrack frames show "
              "only the person, the PCL cloud shows the room too.", "",
              "### Synthetic sequences (cold start, 320x240)", "",
              "| sequence | what | frames | distance (m) | MPJPE 15 OpenNI (mm) | MPJPE 25 (mm) | tracked | "
              "first skeleton | user ids | fps |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, note_, results in synth:
        for r in results:
            dist = f"{r['distance'][0]:.1f}-{r['distance'][1]:.1f}" if "distance" in r else "-"
            lines.append(f"| {r['name']} | {note_} | {r['frames']} | {dist} | {r['mpjpe15']:.0f} | "
                         f"{r['mpjpe25']:.0f} | {100 * r['tracked']:.1f} % | {r['init_frame']} | "
                         f"{', '.join(map(str, r['ids']))} | {r['fps']:.0f} |")
    if ui:
        lines += ["", "### The UI thread while the tracker works", "",
                  "The emulated Kinect streams the walk at 30 fps through the USB driver; the main thread calls the "
                  "source's refresh() at 60 Hz (what the session's tick calls first: it drains the driver's "
                  "queue, hands the newest depth frame over, takes the skeletons finished); the tracker in its own "
                  "process (the default) and, in the same run, in a thread of this one.", "",
                  "| tracker in | ticks | median (ms) | p95 (ms) | p99 (ms) | UI thread's CPU p95 (ms) | "
                  "tracked fps | frames handed over | dropped (a newer came) | tracked on the UI thread | "
                  "tracked in this process |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for u in ui:
            lines.append(f"| {u['track_in']} | {u['ticks']} | {u['median']:.3f} | {u['p95']:.3f} | {u['p99']:.3f} | "
                         f"{u['cpu p95']:.3f} | {u['tracked fps']:.1f} | {u['frames seen']} | {u['dropped']} | "
                         f"{u['on the UI thread']} | {u['in this process']} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="real," + ",".join(SEQUENCES) + ",ui")
    ap.add_argument("--blas-threads", choices=("1", "default"), default="1",
                    help="numpy's BLAS threads (1: as in the tracker's process; write it --blas-threads=default)")
    ap.add_argument("--frames", type=int, default=None, help="first N frames of each sequence")
    ap.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    ap.add_argument("--save", default=None, help="save the rendered sequences (.npz, see "
                    "evaluation.synthetic.load_sequence) here")
    args = ap.parse_args(argv)
    data = data_dir()
    if not data.is_dir():
        print("../shared/data is absent: no real frames, no BVH motions to render", file=sys.stderr)
        return 2
    only = args.only.split(",")
    real, synth, ui = [], [], None
    if "real" in only:
        for name, path in real_frames(data):
            r = bench_real(path)
            real.append((name, r))
            ok = r["users"] and _passes(r["check"], r["legs"])
            print(f"real {name}: first {r['first']} users {r['users']} {'pass' if ok else 'FAIL'} "
                  f"({r.get('passing', 0)} of {r['users']} users pass) "
                  f"{r['fps']:.0f} fps, {r['fps learnt']:.0f} once the room is learnt", flush=True)
    for name in SEQUENCES:
        if name not in only:
            continue
        seq = make_sequence(name, data, args.frames)
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            seq.save(Path(args.save) / f"{name}.npz")
        results = bench_sequence(seq)
        synth.append((name, seq.info["note"], results))
        for r in results:
            print(f"{r['name']:12s} frames {r['frames']:4d}  MPJPE15 {r['mpjpe15']:5.1f}  MPJPE25 "
                  f"{r['mpjpe25']:5.1f}  tracked {100 * r['tracked']:5.1f} %  first {r['init_frame']}  "
                  f"ids {r['ids']}  {r['fps']:.1f} fps", flush=True)
    if "ui" in only:
        ui = [ui_thread(data, track_in) for track_in in ("process", "thread")]
        for u in ui:
            if u["fell back"]:
                print(f"the tracker did not run in its own process: {u['fell back']}", file=sys.stderr)
            print(f"UI thread, tracker in a {u['track_in']}: median {u['median']:.3f} ms, p95 {u['p95']:.3f} ms, "
                  f"tracker {u['tracked fps']:.1f} fps, on the UI thread {u['on the UI thread']}", flush=True)
    note = (f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, one process on "
            f"a shared 2-core machine, numpy's BLAS on {'one thread (as in the tracker process)' if BLAS_THREADS == '1' else 'its default threads'}, "
            f"frame rates the best of {PASSES} passes; `python scripts/bench_tracker.py`"
            + (f" --frames {args.frames}" if args.frames else "") + f", {time.strftime('%Y-%m-%d')}.")
    if not args.no_write:
        write_section(REPO / "docs" / "benchmarks.md", START, END,
                      f"{START}\n{render(real, synth, ui, note)}\n{END}")
        print("wrote docs/benchmarks.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
