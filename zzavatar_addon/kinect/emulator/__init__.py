"""A Kinect v1 emulated at the USB level (`--emulate`, tests, benchmarks); it drives the real driver, which never imports it.

bus: the isochronous bus and its microframe clock; camera: the camera's and motor's
replies; frames: what the camera sees; backend: the pyusb backend that puts them together.
"""

from .backend import EmulatedBackend, EmulatedKinect, emulated_backend
from .bus import EmuClock
from .frames import ArrayFrames, FakenectFrames, SyntheticScene

__all__ = ["ArrayFrames", "EmuClock", "EmulatedBackend", "EmulatedKinect", "FakenectFrames", "SyntheticScene", "emulated_backend"]
