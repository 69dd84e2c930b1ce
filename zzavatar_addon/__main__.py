"""`python -m zzavatar_addon SUBCOMMAND ...`: the one command-line entry point."""

import argparse
import sys

from .cli import convert, demo, overlay, play, prepare, retarget, vmc
from .core.errors import ZZError, report_error
from .kinect import cli as kinect_cli


def build_parser():
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="python -m zzavatar_addon",
                                     description="ZZavatar for Blender, from the command line.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    convert.add_parsers(sub)
    demo.add_parser(sub)
    play.add_parser(sub)
    prepare.add_parser(sub)
    overlay.add_parser(sub)
    retarget.add_parser(sub)
    kinect_cli.add_parser(sub)
    vmc.add_parser(sub)
    return parser


def main(argv=None):
    """Run one subcommand; returns its exit status."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ZZError as exc:  # user-facing problems: one line, no traceback
        return report_error(exc)


if __name__ == "__main__":
    sys.exit(main())
