"""Vectorised numpy conversions: packed depth and IR, Bayer, millimetres, point clouds."""

from dataclasses import dataclass

import numpy as np

from .ids import DEPTH_MM_MAX, DEPTH_RAW_NO_VALUE, HEIGHT, WIDTH

_MASK11 = np.uint16(0x7FF)


def unpack_11bit(raw, width=WIDTH, height=HEIGHT, out=None):
    """Unpack MSB-first 11-bit packed depth into a uint16 (height, width) array."""
    n = width * height
    b = np.frombuffer(raw, dtype=np.uint8, count=n * 11 // 8).reshape(-1, 11)
    r = b.astype(np.uint16)
    if out is None:
        out = np.empty((height, width), dtype=np.uint16)
    o = out.reshape(-1, 8)
    m = _MASK11
    np.bitwise_or(r[:, 0] << 3, r[:, 1] >> 5, out=o[:, 0])
    o[:, 1] = ((r[:, 1] << 6) | (r[:, 2] >> 2)) & m
    o[:, 2] = ((r[:, 2] << 9) | (r[:, 3] << 1) | (r[:, 4] >> 7)) & m
    o[:, 3] = ((r[:, 4] << 4) | (r[:, 5] >> 4)) & m
    o[:, 4] = ((r[:, 5] << 7) | (r[:, 6] >> 1)) & m
    o[:, 5] = ((r[:, 6] << 10) | (r[:, 7] << 2) | (r[:, 8] >> 6)) & m
    o[:, 6] = ((r[:, 8] << 5) | (r[:, 9] >> 3)) & m
    o[:, 7] = ((r[:, 9] << 8) | r[:, 10]) & m
    return out


def pack_bits_reference(values, bits):
    """Pack unsigned integers MSB first at `bits` bits each, via np.packbits (slow, simple)."""
    v = np.asarray(values, dtype=np.uint16).reshape(-1)
    if v.size * bits % 8:
        raise ValueError("pixel count times bit width must be a whole number of bytes")
    if bits < 16 and int(v.max(initial=0)) >> bits:
        raise ValueError(f"values do not fit in {bits} bits")
    shifts = np.arange(bits - 1, -1, -1, dtype=np.uint16)
    bitplane = ((v[:, None] >> shifts) & 1).astype(np.uint8)
    return np.packbits(bitplane.reshape(-1)).tobytes()


def pack_11bit(depth):
    """Pack uint16 depth (values < 2048) MSB first, 8 pixels in 11 bytes, as the camera sends it."""
    v = np.asarray(depth, dtype=np.uint16).reshape(-1, 8)
    if int(v.max(initial=0)) > 0x7FF:
        raise ValueError("depth values do not fit in 11 bits")
    v = v.astype(np.uint32)
    out = np.empty((v.shape[0], 11), dtype=np.uint32)
    out[:, 0] = v[:, 0] >> 3
    out[:, 1] = (v[:, 0] << 5) | (v[:, 1] >> 6)
    out[:, 2] = (v[:, 1] << 2) | (v[:, 2] >> 9)
    out[:, 3] = v[:, 2] >> 1
    out[:, 4] = (v[:, 2] << 7) | (v[:, 3] >> 4)
    out[:, 5] = (v[:, 3] << 4) | (v[:, 4] >> 7)
    out[:, 6] = (v[:, 4] << 1) | (v[:, 5] >> 10)
    out[:, 7] = v[:, 5] >> 2
    out[:, 8] = (v[:, 5] << 6) | (v[:, 6] >> 5)
    out[:, 9] = (v[:, 6] << 3) | (v[:, 7] >> 8)
    out[:, 10] = v[:, 7]
    return (out & 0xFF).astype(np.uint8).tobytes()


def pack_10bit(ir):
    """Pack a uint16 IR array (values < 1024) the way the camera sends it."""
    return pack_bits_reference(ir, 10)


def unpack_10bit(raw, width=WIDTH, height=488):
    """Unpack MSB-first 10-bit packed IR into a uint16 (height, width) array."""
    n = width * height
    r = np.frombuffer(raw, dtype=np.uint8, count=n * 10 // 8).reshape(-1, 5).astype(np.uint16)
    out = np.empty((n // 4, 4), dtype=np.uint16)
    m = np.uint16(0x3FF)
    out[:, 0] = (r[:, 0] << 2) | (r[:, 1] >> 6)
    out[:, 1] = ((r[:, 1] << 4) | (r[:, 2] >> 4)) & m
    out[:, 2] = ((r[:, 2] << 6) | (r[:, 3] >> 2)) & m
    out[:, 3] = ((r[:, 3] << 8) | r[:, 4]) & m
    return out.reshape(height, width)


def mosaic_grbg(rgb):
    """Sample an RGB image into the camera's GRBG Bayer pattern (uint8 (h, w))."""
    rgb = np.asarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    b = np.empty((h, w), dtype=np.uint8)
    b[0::2, 0::2] = rgb[0::2, 0::2, 1]
    b[0::2, 1::2] = rgb[0::2, 1::2, 0]
    b[1::2, 0::2] = rgb[1::2, 0::2, 2]
    b[1::2, 1::2] = rgb[1::2, 1::2, 1]
    return b


def bayer_grbg_to_rgb(bayer, width=WIDTH, height=HEIGHT):
    """Bilinear demosaic of a GRBG Bayer frame (bytes or uint8 array) to uint8 RGB."""
    b = np.frombuffer(bayer, dtype=np.uint8, count=width * height).reshape(height, width) \
        if not isinstance(bayer, np.ndarray) else bayer
    p = np.pad(b, 1, mode="reflect").astype(np.uint16)
    out = np.empty((height, width, 3), dtype=np.uint8)

    def window(dy, dx, oy, ox):
        # the neighbour at offset (dy, dx) of every pixel with parity (oy, ox)
        return p[1 + oy + dy:1 + oy + dy + height - oy:2, 1 + ox + dx:1 + ox + dx + width - ox:2]

    for oy in (0, 1):
        for ox in (0, 1):
            c = window(0, 0, oy, ox)
            horiz = (window(0, -1, oy, ox) + window(0, 1, oy, ox) + 1) >> 1
            vert = (window(-1, 0, oy, ox) + window(1, 0, oy, ox) + 1) >> 1
            cross = (window(0, -1, oy, ox) + window(0, 1, oy, ox)
                     + window(-1, 0, oy, ox) + window(1, 0, oy, ox) + 2) >> 2
            diag = (window(-1, -1, oy, ox) + window(-1, 1, oy, ox)
                    + window(1, -1, oy, ox) + window(1, 1, oy, ox) + 2) >> 2
            if (oy, ox) == (0, 0):      # green on a red row
                r, g, bl = horiz, c, vert
            elif (oy, ox) == (0, 1):    # red
                r, g, bl = c, cross, diag
            elif (oy, ox) == (1, 0):    # blue
                r, g, bl = diag, cross, c
            else:                       # green on a blue row
                r, g, bl = vert, c, horiz
            o = out[oy::2, ox::2]
            o[..., 0] = r
            o[..., 1] = g
            o[..., 2] = bl
    return out


@dataclass(frozen=True)
class ZeroPlane:
    """Depth geometry the camera reports (GET_FIXED_PARAMS) plus its constant shift."""

    dcmos_emitter_dist: float = 7.5     # cm, IR camera to IR projector
    dcmos_rcmos_dist: float = 2.4       # cm, IR camera to RGB camera
    reference_distance: float = 120.0   # mm, distance of the zero plane
    reference_pixel_size: float = 0.1042  # mm, pixel size on the zero plane
    const_shift: float = 200.0          # raw shift offset (ALGORITHM_PARAMS id 0)


def published_mm_table():
    """Lookup table raw (0..2047) -> mm by the published tan formula; 0 = no value."""
    raw = np.arange(2048, dtype=np.float64)
    arg = raw / 2842.5 + 1.1863
    with np.errstate(invalid="ignore"):
        mm = 1000.0 * raw_to_m_tan(raw)
    valid = (arg < np.pi / 2) & (mm > 0) & (mm <= DEPTH_MM_MAX)
    table = np.where(valid, np.rint(mm), 0.0).astype(np.uint16)
    table[DEPTH_RAW_NO_VALUE] = 0
    return table


def raw_to_mm_table(zp=None):
    """Lookup table raw (0..2047) -> mm: the camera's zero-plane geometry as libfreenect
    applies it when zp is given, else the published tan formula; 0 = no value."""
    if zp is None:
        return published_mm_table()
    raw = np.arange(2048, dtype=np.float64)
    fixed_ref_x = (raw - 4.0 * zp.const_shift) / 4.0 - 0.375
    metric = fixed_ref_x * zp.reference_pixel_size
    denom = zp.dcmos_emitter_dist - metric
    with np.errstate(divide="ignore", invalid="ignore"):
        mm = 10.0 * (metric * zp.reference_distance / denom + zp.reference_distance)
    valid = (denom > 0) & (mm > 0) & (mm <= DEPTH_MM_MAX)
    table = np.where(valid, np.rint(mm), 0.0).astype(np.uint16)
    table[DEPTH_RAW_NO_VALUE] = 0
    return table


_PUBLISHED = None


def raw_to_mm(depth_raw, table=None):
    """Convert raw 11-bit depth to millimetres (uint16, 0 where there is no depth)."""
    global _PUBLISHED
    if table is None:
        if _PUBLISHED is None:
            _PUBLISHED = published_mm_table()
        table = _PUBLISHED
    return table[np.minimum(depth_raw, 2047)]


def raw_to_m_tan(raw):
    """Magnenat's published approximation: 0.1236 * tan(raw / 2842.5 + 1.1863) metres."""
    raw = np.asarray(raw, dtype=np.float64)
    return 0.1236 * np.tan(raw / 2842.5 + 1.1863)


def raw_to_m_inverse(raw):
    """The ROS first-order approximation: 1 / (-0.00307 * raw + 3.33) metres."""
    raw = np.asarray(raw, dtype=np.float64)
    return 1.0 / (-0.00307 * raw + 3.33)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the depth camera in pixels at 640x480."""

    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_zero_plane(cls, zp=ZeroPlane()):
        """The pinhole model the zero plane implies (640x480 is 1280x1024 cropped and halved)."""
        f = zp.reference_distance / (2.0 * zp.reference_pixel_size)
        return cls(f, f, WIDTH / 2.0, HEIGHT / 2.0)


# Nicolas Burrus's published checkerboard calibration of a Kinect v1 depth camera
KINECT_V1_DEPTH_INTRINSICS = Intrinsics(594.21434211923247, 591.04053696870778,
                                        339.30780975300314, 242.73913761751615)


def depth_to_points(depth_mm, intrinsics=KINECT_V1_DEPTH_INTRINSICS):
    """Camera-space points in metres (h, w, 3): x right, y down, z forward; NaN where no depth."""
    d = np.asarray(depth_mm)
    h, w = d.shape
    z = d.astype(np.float32) * np.float32(0.001)
    z[d == 0] = np.nan
    u = (np.arange(w, dtype=np.float32) - np.float32(intrinsics.cx)) / np.float32(intrinsics.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(intrinsics.cy)) / np.float32(intrinsics.fy)
    pts = np.empty((h, w, 3), dtype=np.float32)
    pts[..., 0] = z * u[None, :]
    pts[..., 1] = z * v[:, None]
    pts[..., 2] = z
    return pts


NEAR_GREY, FAR_GREY = 500.0, 4500.0   # mm shown white and black in a depth preview


def preview(kind, data, step=2, mm_table=None, out=None):
    """A frame as a viewport background shows it: float32 RGBA (H / step, W / step, 4), rows
    bottom-up, alpha 1. kind "depth": raw 11-bit values as grey, near white, far and none
    black (mm_table: the camera's raw-to-millimetre table); "rgb": uint8 colour. `out`: a
    buffer of that shape to write into."""
    h, w = data.shape[0] // step, data.shape[1] // step
    if out is None or out.shape != (h, w, 4):
        out = np.ones((h, w, 4), np.float32)
    rows = data[::-step, ::step][:h, :w]
    if kind == "depth":
        table = mm_table if mm_table is not None else raw_to_mm_table()
        mm = table[np.minimum(rows, 2047)].astype(np.float32)
        grey = np.clip((FAR_GREY - mm) * (1.0 / (FAR_GREY - NEAR_GREY)), 0.0, 1.0)
        grey[mm == 0] = 0.0
        out[..., 0] = grey
        out[..., 1] = grey
        out[..., 2] = grey
    else:
        np.multiply(rows, 1.0 / 255.0, out=out[..., :3])
    return out
