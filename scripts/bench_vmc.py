"""The VMC receiver: packets per second it sustains while Blender's UI tick stays under budget, and latency.

A child process sends a real CMU motion as VMC (our sender's datagrams: bundles of bones, then OK
and T) to 127.0.0.1 at a fixed rate of datagrams per second; this process listens with the VMC
source and ticks a live session at 60 Hz driving the sample humanoid in Blender (bpy), as the
viewport timer does. Per rate: the datagrams sent and read (the rest the system dropped), frames
delivered, the tick's work (median, p95, max; budget 2 ms), and the latency from the datagram
completing a frame arriving to its pose being applied (includes the wait for the next tick) and
from the tick's drain to the apply. Also: the parser alone, datagrams per second on one core.

    python scripts/bench_vmc.py [--seconds 3] [--rates 300,1000,3000,10000] [--no-write]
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


# (label, VmcSource options): the receiver as it was (a thread, every frame handed over), a thread
# handing over at most 120 frames a second, and the default: a child process doing the same.
MODES = (("thread, every frame", {"receive_in": "thread", "max_rate": None}),
         ("thread, 120 frames/s", {"receive_in": "thread"}),
         ("process, 120 frames/s", {"receive_in": "process"}))


def run_rate(bpy, frames, rate, seconds, mode):
    from zzavatar_addon.blender.avatar import import_avatar
    from zzavatar_addon.blender.driver import AvatarDriver
    from zzavatar_addon.motion.pipeline import MotionPipeline
    from zzavatar_addon.session.live import DrivenAvatar, LiveSession
    from zzavatar_addon.sources.vmc import VmcSource
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    armature, _, _ = import_avatar(bpy.context, REPO / "sample_assets" / "humanoid" / "humanoid.obj")
    driver = AvatarDriver(armature)
    label, options = mode
    source = VmcSource(port=0, **options)
    session = LiveSession(source)
    latencies = []

    def apply(pose):
        driver.apply(pose)
        if source.packet_arrival is not None:
            latencies.append(time.monotonic() - source.packet_arrival)

    session.add_avatar(DrivenAvatar("humanoid", MotionPipeline.for_skeleton(driver.skeleton), apply))
    session.start()
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Event()
    out_r, out_w = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child, args=(source.port, frames, rate, seconds, ready, out_w))
    child.start()
    ready.set()
    ticks = []
    next_tick = time.monotonic()
    end = next_tick + seconds + 1.0      # then a second to read what is still queued
    while time.monotonic() < end:
        next_tick += TICK
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t0 = time.perf_counter()
        session.tick()
        ticks.append(time.perf_counter() - t0)
    child.join(10)
    sent = out_r.recv() if out_r.poll(1) else 0
    parser = source.parser
    stats = session.stats
    session.stop()
    ticks_ms = np.array(ticks[5:]) * 1000
    lat = np.array(latencies[5:]) * 1000
    return {"mode": label, "in_process": source.in_process, "rate": rate, "sent": sent, "read": parser.packets, "malformed": parser.dropped,
            "counted": source.system_dropped,
            "frames": parser.frames, "delivered": stats.samples, "queue_dropped": source.stats.dropped,
            "applied": stats.applied, "tick_med": float(np.median(ticks_ms)), "tick_p95": float(np.percentile(ticks_ms, 95)),
            "tick_max": float(ticks_ms.max()), "lat_med": float(np.median(lat)) if lat.size else float("nan"),
            "lat_p95": float(np.percentile(lat, 95)) if lat.size else float("nan"),
            "drain_to_apply": stats.latency_ms, "seconds": seconds}


def _child(port, frames, rate, seconds, ready, out):
    out.send(_send(port, frames, rate, seconds, ready))


def render(rows, parse, per_frame, bvh, version, load):
    lines = [START, f"## VMC receiver (issue 14), Blender {version}", "",
             f"`python scripts/bench_vmc.py`: a child process sends {bvh} as VMC (our sender's datagrams, "
             f"{per_frame:.1f} a frame: bundles of the bones under 1400 bytes, then OK and T) to 127.0.0.1 at a fixed "
             "rate; the VMC source receives while a live session ticks at 60 Hz driving the sample "
             "humanoid (bpy), the receiver in each of three ways in turn (same run): reading and parsing in a thread "
             "of Blender's process handing over every frame (as it was), the same thread handing over at most 120 frames "
             "a second (newer ones replacing one not yet handed over), and the default, a child process reading and "
             "parsing, sending at most 120 finished frames a second to a light thread here. "
             "Tick: the UI thread's work per tick (drain, solve, apply), budget 2 ms. Latency: from "
             "the source reading the datagram completing a frame to its pose applied (includes waiting for the next tick, "
             f"8.3 ms on average at 60 Hz); drain to apply: within the tick. Load average at the start: {load}.", "",
             "| receiver | datagrams/s sent | read | not read | counted dropped by the system | frames/s parsed | samples/s to the tick | tick median ms | "
             "tick p95 ms | tick max ms | latency median ms | latency p95 ms | drain to apply ms |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lost = r["sent"] - r["read"]
        lines.append(f"| {r['mode']} | {r['sent'] / r['seconds']:.0f} | {r['read'] / r['seconds']:.0f} | {lost} "
                     f"({100 * lost / max(r['sent'], 1):.1f}%) | {r['counted']} | {r['frames'] / r['seconds']:.0f} | "
                     f"{r['delivered'] / r['seconds']:.0f} | "
                     f"{r['tick_med']:.3f} | {r['tick_p95']:.3f} | {r['tick_max']:.2f} | {r['lat_med']:.1f} | "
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
        rows = [run_rate(bpy, frames, int(r), args.seconds, mode) for r in args.rates.split(",") for mode in MODES]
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
