"""Depth frames in a stated unit (11-bit disparity, millimetres or metres), checked and turned into metres."""

import numpy as np

from ..core.errors import ZZError
from .camera import RAW_NO_VALUE, raw_to_metres

DISPARITY, MILLIMETRES, METRES = "disparity", "mm", "m"
UNITS = (DISPARITY, MILLIMETRES, METRES)
NEAREST, FARTHEST = 0.3, 12.0        # metres: what a depth camera can report at all
RAW_FARTHEST = 1090                  # 11-bit values above this (up to 2046) mean no real depth
ODD_SHARE = 0.05                     # a frame with more values that fit another unit is refused


def _share(flags, of):
    return float(np.count_nonzero(flags)) / max(int(np.count_nonzero(of)), 1)


def to_metres(depth, unit, shape=None, step=1):
    """Depth (h, w) float32 metres, 0 where there is none, from a frame in `unit`.

    shape: the (h, w) expected, or None for any; step: only every step-th pixel of every
    step-th row is converted (the whole frame is checked). Raises ZZError when the frame is empty,
    not 2-D, of another shape, or holds values that do not fit the unit (millimetres given
    as metres, disparity as millimetres...): the unit is never guessed."""
    if unit not in UNITS:
        raise ZZError(f"unknown depth unit {unit!r}: use one of {', '.join(UNITS)}")
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        raise ZZError(f"a depth frame is a 2-D image; got an array of shape {d.shape}")
    if shape is not None and d.shape != tuple(shape):
        raise ZZError(f"depth frame of {d.shape[1]}x{d.shape[0]} pixels, expected "
                      f"{shape[1]}x{shape[0]}")
    if not (np.issubdtype(d.dtype, np.integer) or np.issubdtype(d.dtype, np.floating)):
        raise ZZError(f"depth values must be numbers, not {d.dtype}")
    if unit == DISPARITY:
        return _from_disparity(d, step)
    if unit == MILLIMETRES:
        return _from_mm(d, step)
    return _from_metres(d, step)


def _from_disparity(d, step):
    if not np.issubdtype(d.dtype, np.integer):
        raise ZZError(f"11-bit disparity comes as integers, not {d.dtype}")
    if d.min() < 0 or d.max() > RAW_NO_VALUE:
        raise ZZError(f"11-bit disparity lies in 0..{RAW_NO_VALUE}; this frame holds "
                      f"{d.min()}..{d.max()}: is it in millimetres?")
    seen = (d > 0) & (d < RAW_NO_VALUE)
    if _share(seen & (d > RAW_FARTHEST), seen) > ODD_SHARE:
        raise ZZError("most values lie beyond the range 11-bit disparity can mean (above "
                      f"{RAW_FARTHEST}): is the frame in millimetres?")
    return raw_to_metres(d[::step, ::step].astype(np.uint16))


def _from_mm(d, step):
    v = d.astype(np.float32)
    if np.issubdtype(d.dtype, np.floating):
        v = np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)
    if v.min() < 0:
        raise ZZError("depth in millimetres cannot be negative")
    seen = v > 0
    if v.max() > FARTHEST * 1000:
        raise ZZError(f"values up to {v.max():.0f} are farther than any depth camera sees "
                      f"({FARTHEST * 1000:.0f} mm)")
    if _share(seen & (v < NEAREST * 1000), seen) > 0.5:
        raise ZZError("most values are under 300, nearer than a depth camera sees in "
                      "millimetres: is the frame in metres?")
    if np.issubdtype(d.dtype, np.integer) and _share(d == RAW_NO_VALUE, seen) > ODD_SHARE:
        raise ZZError(f"many pixels hold exactly {RAW_NO_VALUE}, the 11-bit disparity's "
                      "'no value': is the frame raw disparity?")
    v = v[::step, ::step]
    v[v < NEAREST * 1000] = 0.0
    return v * np.float32(0.001)


def _from_metres(d, step):
    if not np.issubdtype(d.dtype, np.floating):
        raise ZZError(f"depth in metres comes as floats, not {d.dtype}: is it in millimetres "
                      "or disparity?")
    v = np.nan_to_num(d.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if v.min() < 0:
        raise ZZError("depth in metres cannot be negative")
    if v.max() > FARTHEST:
        raise ZZError(f"values up to {v.max():.0f} are farther than any depth camera sees "
                      f"({FARTHEST:.0f} m): is the frame in millimetres?")
    v = np.ascontiguousarray(v[::step, ::step])
    v[v < NEAREST] = 0.0
    return v

