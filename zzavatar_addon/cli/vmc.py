"""`vmc send SOURCE --to HOST:PORT`: stream a take, Kinect v2 CSV or BVH as VMC in real time, without Blender."""

import sys
import time


def add_parser(subparsers):
    """Add the vmc subcommand and its send command."""
    p = subparsers.add_parser("vmc", help="the VMC protocol (OSC over UDP): send a performance to a VMC application")
    sub = p.add_subparsers(dest="vmc_command", required=True, metavar="COMMAND")
    s = sub.add_parser("send", help="stream a take, Kinect v2 CSV or BVH as VMC bones in real time")
    s.add_argument("source", metavar="SOURCE", help="a take (.zztake), Kinect v2 CSV (.csv) or BVH (.bvh)")
    s.add_argument("--to", default="127.0.0.1:39539", metavar="HOST:PORT",
                   help="the VMC receiver (Marionette): VSeeFace, Warudo, VMC ... (default 127.0.0.1:39539)")
    s.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    s.add_argument("--loop", action="store_true", help="start again at the end (Ctrl+C stops)")
    s.add_argument("--rate", type=float, default=120.0, metavar="HZ",
                   help="how often to look for new samples (default 120 per second)")
    s.set_defaults(func=run_send)


def run_send(args, out=sys.stdout):
    """Send the source's samples as they fall due; returns the exit status."""
    from ..core.errors import ZZError
    from ..sources.factory import source_for_path
    from ..sources.vmc import parse_address
    from ..vmc.sender import VmcSender
    if args.speed <= 0:
        raise ZZError("--speed must be more than 0")
    host, port = parse_address(args.to)
    source = source_for_path(args.source, speed=args.speed, loop=args.loop, threaded=False)
    if source.kind == "vmc":
        raise ZZError("vmc send needs a file to send (a take, Kinect v2 CSV or BVH), not a VMC address")
    if not source.available():
        raise source.problem or ZZError(f"the {source.kind} source is not available")
    sender = VmcSender(host, port)
    source.start()
    period = 1.0 / args.rate
    started = time.monotonic()
    print(f"sending {args.source} to {sender.address} as VMC ({len(source.recording)} samples, "
          f"{source.recording.duration / args.speed:.1f} s)", file=out, flush=True)
    try:
        while not source.finished:
            samples = source.refresh()
            if samples:
                sender.send(samples[-1], tracking=True)
            time.sleep(period)
    except KeyboardInterrupt:
        pass
    finally:
        source.stop()
        sender.close()
    took = time.monotonic() - started
    print(f"sent {sender.frames} frames ({sender.datagrams} datagrams) in {took:.1f} s"
          + (f", {sender.errors} refused by the system" if sender.errors else ""), file=out)
    return 0
