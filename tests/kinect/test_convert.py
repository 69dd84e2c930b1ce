"""Conversions: packing, Bayer, millimetres, point clouds."""

import time

import numpy as np
import pytest

from zzavatar_addon.kinect import convert as c
from zzavatar_addon.kinect.protocol import CameraProtocol


def test_unpack_11bit_equals_bitwise_reference():
    rng = np.random.default_rng(1)
    d = rng.integers(0, 2048, (480, 640), dtype=np.uint16)
    ref = c.pack_bits_reference(d, 11)
    assert c.pack_11bit(d) == ref
    assert np.array_equal(c.unpack_11bit(ref), d)
    assert len(ref) == 640 * 480 * 11 // 8


def test_unpack_known_bytes():
    # 8 pixels 0x7FF, 0, 1, 2, 0x400, 3, 5, 0x123 packed MSB first by hand
    vals = [0x7FF, 0, 1, 2, 0x400, 3, 5, 0x123]
    bits = "".join(format(v, "011b") for v in vals)
    raw = int(bits, 2).to_bytes(11, "big")
    out = c.unpack_11bit(raw, width=8, height=1)
    assert out.ravel().tolist() == vals


def test_unpack_under_3ms():
    d = np.random.default_rng(2).integers(0, 2048, (480, 640), dtype=np.uint16)
    raw = c.pack_11bit(d)
    best = min(_timed(c.unpack_11bit, raw) for _ in range(20))
    assert best < 0.003, f"unpack took {best * 1e3:.2f} ms"


def _timed(fn, *a):
    t0 = time.perf_counter()
    fn(*a)
    return time.perf_counter() - t0


def test_10bit_round_trip():
    ir = np.random.default_rng(3).integers(0, 1024, (488, 640), dtype=np.uint16)
    assert np.array_equal(c.unpack_10bit(c.pack_10bit(ir)), ir)


def test_bayer_constant_and_smooth():
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[...] = (200, 100, 50)
    assert np.array_equal(c.bayer_grbg_to_rgb(c.mosaic_grbg(rgb)), rgb)
    y, x = np.mgrid[0:480, 0:640]
    smooth = np.stack([x * 255 // 639, y * 255 // 479, (x + y) * 255 // 1118], -1).astype(np.uint8)
    out = c.bayer_grbg_to_rgb(c.mosaic_grbg(smooth).tobytes())
    assert np.abs(out.astype(int) - smooth.astype(int))[2:-2, 2:-2].max() <= 2


def test_bayer_pattern_is_grbg():
    b = np.zeros((4, 4), np.uint8)
    b[0::2, 1::2] = 255   # red sites only
    out = c.bayer_grbg_to_rgb(b, width=4, height=4)
    assert out[0, 1].tolist() == [255, 0, 0]
    assert out[1, 0, 2] == 0


def test_published_mm_table_matches_formula():
    table = c.published_mm_table()
    raw = np.arange(0, 1092)
    mm = 1000 * c.raw_to_m_tan(raw)
    ok = mm <= 10000
    assert np.all(np.abs(table[raw][ok].astype(float) - mm[ok]) <= 0.5)
    assert table[2047] == 0 and table[1100] == 0
    d = np.array([[600, 2047]], np.uint16)
    assert c.raw_to_mm(d).tolist() == [[table[600], 0]]


def test_device_mm_agrees_with_published_formula(inits_path, emulated):
    """The camera's own zero-plane geometry against Magnenat's tan fit (OpenKinect wiki)."""
    import usb.core
    k, b = emulated(inits=inits_path)
    cam = usb.core.find(backend=b, idProduct=0x02AE)
    zp = CameraProtocol(cam).read_zero_plane()
    dev_table = c.raw_to_mm_table(zp)
    raw = np.arange(1092)
    pub = 1000 * c.raw_to_m_tan(raw)
    ours = dev_table[raw].astype(float)
    # The wiki states its published fits are within about 2 cm up to 2.5 m and about
    # 10 cm at 4 m; the camera's own geometry must agree with the tan fit to that order
    # (measured here: 9.6 mm up to 2 m, 23 mm up to 2.5 m, 99 mm up to 4 m).
    for hi, tol in ((2000, 10), (2500, 25), (4000, 100)):
        sel = (pub > 400) & (pub < hi)
        assert np.abs(ours[sel] - pub[sel]).max() <= tol, hi
    assert dev_table[2047] == 0


def test_point_cloud():
    d = np.zeros((480, 640), np.uint16)
    d[240, 320] = 2000
    d[100, 500] = 1000
    intr = c.Intrinsics(500.0, 500.0, 320.0, 240.0)
    p = c.depth_to_points(d, intr)
    assert p.shape == (480, 640, 3)
    assert np.allclose(p[240, 320], [0, 0, 2.0])
    assert np.allclose(p[100, 500], [(500 - 320) / 500 * 1.0, (100 - 240) / 500 * 1.0, 1.0])
    assert np.isnan(p[0, 0]).all()
    f = c.Intrinsics.from_zero_plane()
    assert 570 < f.fx < 580


def test_a_depth_preview_is_grey_by_distance_rows_bottom_up():
    from zzavatar_addon.kinect.convert import FAR_GREY, NEAR_GREY, preview, raw_to_mm_table
    table = raw_to_mm_table()
    raw_at = lambda mm: int(np.argmin(np.abs(table[:2047].astype(float) - mm)))   # noqa: E731
    depth = np.full((480, 640), 2047, np.uint16)                  # no depth anywhere...
    depth[:240] = raw_at(NEAR_GREY)                               # ...but near at the top
    depth[240:, :320] = raw_at(FAR_GREY)                          # far at the bottom left
    depth[240:, 320:] = raw_at((NEAR_GREY + FAR_GREY) / 2)        # half-way at the bottom right
    rgba = preview("depth", depth, 2, table)
    assert rgba.shape == (240, 320, 4) and rgba.dtype == np.float32 and np.all(rgba[..., 3] == 1.0)
    grey = rgba[..., 0]
    assert np.array_equal(grey, rgba[..., 1]) and np.array_equal(grey, rgba[..., 2])
    assert np.allclose(grey[120:], 1.0, atol=0.01)                # the top of the frame is the last rows
    assert np.allclose(grey[:120, :160], 0.0, atol=0.01) and np.allclose(grey[:120, 160:], 0.5, atol=0.01)
    none = np.full((480, 640), 2047, np.uint16)
    assert not preview("depth", none, 2, table)[..., :3].any()
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[1, 0] = (255, 51, 0)                                      # a sampled pixel of the top row pair
    colour = preview("rgb", rgb, 2)
    assert np.allclose(colour[-1, 0], (1.0, 0.2, 0.0, 1.0)) and not colour[:-1, :, :3].any()
