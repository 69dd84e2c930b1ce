"""The VMC receiver: packets per second it sustains while Blender's UI tick stays under budget, and latency.

A child process sends a real CMU motion as VMC (our sender's datagrams: bundles of bones, then OK
and T) to 127.0.0.1 at a fixed rate of datagrams per second; this process listens with the VMC
source and ticks a live session at 60 Hz driving the sample humanoid in Blender (bpy), as the
viewport timer does. Per rate: the datagrams sent and read (the rest the system dropped), frames
delivered, the tick's work (median, p95, max; budget 2 ms), and the latency from the datagram
completing a frame arriving to its pose being applied (includes the wait for the next tick) and
from the tick's drain to the apply. Also: the parser alone, datagrams per second on one core.

    python scripts/bench_vmc.py [--seconds 3] [--rates 300,1000,3000,10000] [--modes 0,1,2,3] [--no-write]
"""

import argparse
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scripts.benchdoc import REPO, data_dir, write_section  # noqa: E402

START, END = "<!-- vmc:start -->", "<!-- vmc:end -->"
TICK = 1 / 60
BUDGET_MS = 2.0


def _datagrams(bvh):
    from zzavatar_addon.sources.bvh import BvhSource
    from zzavatar_addon.vmc.sender import VmcFrameBuilder, packets
    source = BvhSource(bvh, speed=None, threaded=False, batch=10 ** 6)
    source.start()
    samples = source.refresh()[::2]
    source.stop()
    builder = VmcFrameBuilder()
    return [packets(builder.messages(s, True, s.timestamp)) for s in samples]


def _send(port, frames, rate, seconds, ready):
    import socket
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ready.wait()
    flat = [d for f in frames for d in f]
    start = time.perf_counter()
    sent = 0
    while True:
        now = time.perf_counter() - start
        if now >= seconds:
            break
        due = int(now * rate)
        while sent < due:
            sock.sendto(flat[sent % len(flat)], ("127.0.0.1", port))
            sent += 1
        time.sleep(0.0005)
    sock.close()
    return sent


def parser_speed(frames, repeat=3):
    """Datagrams per second the parser and the frame-to-sample step take on one core."""
    from zzavatar_addon.vmc.frames import to_sample
    from zzavatar_addon.vmc.receiver import VmcParser
    flat = [d for f in frames for d in f][:3000]
    best = 0.0
    for _ in range(repeat):
        p = VmcParser()
        t0 = time.perf_counter()
        for d in flat:
            for frame in p.feed(d, 0.0):
                to_sample(frame, 0.0)
        best = max(best, len(flat) / (time.perf_counter() - t0))
    return best, len(flat) / max(1, p.frames)


# (label, VmcSource options, session class): the receiver as it was (a thread, every frame handed
# over), a thread handing over at most 120 frames a second, a child process doing the same with
# every sample solved (as the session did), and the default: the child with the newest solved.
MODES = (("thread, every frame", {"receive_in": "thread", "max_rate": None}, "every"),
         ("thread, 120 frames/s", {"receive_in": "thread"}, "every"),
         ("process, 120 frames/s, every sample solved", {"receive_in": "process"}, "every"),
         ("process, 120 frames/s, newest solved", {"receive_in": "process"}, "newest"))


def _session_class(solve):
    """LiveSession, or one solving every sample of a tick (each stepped as a tick of its own, as it was)."""
    from zzavatar_addon.session.live import LiveSession
    if solve == "newest":
        return LiveSession

    class EverySampleSolved(LiveSession):
        @staticmethod
        def _step(group, samples):
            for s in samples:
                LiveSession._step(group, [s])

    return EverySampleSolved


def _run_delay():
    """Seconds this thread has waited for a core so far (Linux's schedstat), or 0.0 where not told."""
    try:
        with open("/proc/thread-self/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return 0.0


def run_rate(bpy, frames, rate, seconds, mode):
    from zzavatar_addon.blender.avatar import import_avatar
    from zzavatar_addon.blender.driver import AvatarDriver
    from zzavatar_addon.motion.pipeline import MotionPipeline
    from zzavatar_addon.session.live import DrivenAvatar
    from zzavatar_addon.sources.vmc import VmcSource
    import os
    load = os.getloadavg()[0]
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    armature, _, _ = import_avatar(bpy.context, REPO / "sample_assets" / "humanoid" / "humanoid.obj")
    driver = AvatarDriver(armature)
    label, options, solve = mode
    source = VmcSource(port=0, **options)
    session = _session_class(solve)(source)
    latencies = []

    def apply(pose):
        driver.apply(pose)
        if source.packet_arrival is not None:
            latencies.append(time.monotonic() - source.packet_arrival)

    pipeline = MotionPipeline.for_skeleton(driver.skeleton)
    session.add_avatar(DrivenAvatar("humanoid", pipeline, apply))
    session.start()
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Event()
    out_r, out_w = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child, args=(source.port, frames, rate, seconds, ready, out_w))
    child.start()
    ready.set()
    ticks, cpu, waits = [], [], []
    next_tick = time.monotonic()
    end = next_tick + seconds + 1.0      # then a second to read what is still queued
    while time.monotonic() < end:
        next_tick += TICK
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        w0 = _run_delay()
        t0, c0 = time.perf_counter(), time.thread_time()
        session.tick()
        ticks.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        waits.append(_run_delay() - w0)
    child.join(10)
    sent = out_r.recv() if out_r.poll(1) else 0
    parser = source.parser
    stats = session.stats
    session.stop()
    ticks_ms = np.array(ticks[5:]) * 1000
    cpu_ms = np.array(cpu[5:]) * 1000
    wait_ms = np.array(waits[5:]) * 1000
    lat = np.array(latencies[5:]) * 1000
    return {"mode": label, "load": load, "in_process": source.in_process, "rate": rate, "sent": sent, "read": parser.packets, "malformed": parser.dropped,
            "counted": source.system_dropped,
            "frames": parser.frames, "delivered": stats.samples, "queue_dropped": source.stats.dropped,
            "applied": stats.applied, "tick_med": float(np.median(ticks_ms)), "tick_p95": float(np.percentile(ticks_ms, 95)),
            "tick_max": float(ticks_ms.max()), "cpu_med": float(np.median(cpu_ms)),
            "cpu_p95": float(np.percentile(cpu_ms, 95)), "wait_p95": float(np.percentile(wait_ms, 95)),
            "over": float(np.mean(ticks_ms > BUDGET_MS)), "solved": pipeline.solver.fast_frames + pipeline.solver.general_frames, "lat_med": float(np.median(lat)) if lat.size else float("nan"),
            "lat_p95": float(np.percentile(lat, 95)) if lat.size else float("nan"),
            "drain_to_apply": stats.latency_ms, "seconds": seconds}


def _child(port, frames, rate, seconds, ready, out):
    out.send(_send(port, frames, rate, seconds, ready))


def render(rows, parse, per_frame, bvh, version, load):
    lines = [START, f"## VMC receiver (issue 14), Blender {version}", "",
             f"`python scripts/bench_vmc.py`: a child process sends {bvh} as VMC (our sender's datagrams, "
             f"{per_frame:.1f} a frame: bundles of the bones under 1400 bytes, then OK and T) to 127.0.0.1 at a fixed "
             "rate; the VMC source receives while a live session ticks at 60 Hz driving the sample "
             "humanoid (bpy), the receiver in each of four ways in turn (same run): reading and parsing in a thread "
             "of Blender's process handing over every frame (as it was), the same thread handing over at most 120 frames "
             "a second (newer ones replacing one not yet handed over), and a child process reading and "
             "parsing, sending at most 120 finished frames a second to a light thread here, with the session solving "
             "every sample a tick brings (as it did) and, the default, only the newest (the earlier ones still go "
             "through the facing and position filters and into the take). "
             "Tick: the UI thread's work per tick (drain, filter, solve, apply), wall time, budget 2 ms; tick CPU: "
             "the same tick's CPU time on its thread; tick waiting: the time in the tick that the thread was ready "
             "but the system ran something else on the 2 cores (Linux's schedstat run delay; wall = CPU + waiting + "
             "anything else, such as the interpreter lock). Latency: from "
             "the source reading the datagram completing a frame to its pose applied (includes waiting for the next tick, "
             f"8.3 ms on average at 60 Hz); drain to apply: within the tick. Load: the 1-minute load average as the row began (2 cores); "
             f"at the start: {load}.", "",
             "| receiver | load | datagrams/s sent | read | not read | counted dropped by the system | frames/s parsed | samples/s to the tick | "
             "solves/s | tick median ms | tick p95 ms | tick max ms | ticks over 2 ms | tick CPU median ms | tick CPU p95 ms | "
             "tick waiting p95 ms | latency median ms | latency p95 ms | drain to apply ms |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lost = r["sent"] - r["read"]
        lines.append(f"| {r['mode']} | {r['load']:.1f} | {r['sent'] / r['seconds']:.0f} | {r['read'] / r['seconds']:.0f} | {lost} "
                     f"({100 * lost / max(r['sent'], 1):.1f}%) | {r['counted']} | {r['frames'] / r['seconds']:.0f} | "
                     f"{r['delivered'] / r['seconds']:.0f} | {r['solved'] / r['seconds']:.0f} | "
                     f"{r['tick_med']:.3f} | {r['tick_p95']:.3f} | {r['tick_max']:.2f} | {100 * r['over']:.1f}% | "
                     f"{r['cpu_med']:.3f} | {r['cpu_p95']:.3f} | {r['wait_p95']:.3f} | {r['lat_med']:.1f} | "
                     f"{r['lat_p95']:.1f} | {r['drain_to_apply']:.2f} |")
    lines += ["", "The source counts the datagrams the system dropped (Linux's SO_RXQ_OVFL, told with the next "
              "datagram queued, so the last burst's drops may be missing) and shows them in its status line.",
              "", f"The parser alone (python-osc and the frame to a template sample, one core): {parse:.0f} datagrams/s.",
              END]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--rates", default="300,1000,3000,10000")
    ap.add_argument("--modes", default=",".join(map(str, range(len(MODES)))),
                    help="which receivers, by index: " + "; ".join(f"{i} {m[0]}" for i, m in enumerate(MODES)))
    ap.add_argument("--data", default=None)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    import os

    import bpy

    import zzavatar_addon
    bvh = data_dir(args.data) / "bvh" / "cmu_12_01_walk.bvh"
    if not bvh.exists():
        print(f"no {bvh}", file=sys.stderr)
        return 1
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    frames = _datagrams(bvh)
    parse, per_frame = parser_speed(frames)
    zzavatar_addon.register()
    try:
        modes = [MODES[int(i)] for i in args.modes.split(",")]
        rows = [run_rate(bpy, frames, int(r), args.seconds, mode) for r in args.rates.split(",") for mode in modes]
        for r in rows:
            if r["mode"].startswith("process") and r["in_process"]:
                print(f"warning: {r['in_process']}", file=sys.stderr)
    finally:
        zzavatar_addon.unregister()
    text = render(rows, parse, per_frame, bvh.name, bpy.app.version_string, load)
    print(text)
    if not args.no_write:
        write_section(REPO / "docs" / "benchmarks.md", START.replace("vmc", f"vmc-{bpy.app.version[0]}"),
                      END.replace("vmc", f"vmc-{bpy.app.version[0]}"),
                      text.replace(START, START.replace("vmc", f"vmc-{bpy.app.version[0]}"))
                      .replace(END, END.replace("vmc", f"vmc-{bpy.app.version[0]}")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
