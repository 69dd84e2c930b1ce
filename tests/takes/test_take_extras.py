"""Takes keeping a sender's own bones (fingers, eyes) and blend shapes (version 2): round trip,
version 1 takes unchanged, malformed extras refused with the file and where."""

import json

import numpy as np
import pytest

from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.motion import quaternions as qt
from zzavatar_addon.motion.sample import PoseSample, RichSample
from zzavatar_addon.sources.files import TakeSource
from zzavatar_addon.takes.format import TakeWriter, read_take

from ..conftest import REPO

BONES = ("Hips", "LeftIndexDistal", "LeftEye")
SHAPES = ("Joy", "Blink_L")


def _rich(i, rng):
    s = RichSample.of_arrays(1.0 + i / 60, rng.normal(size=(25, 3)), np.full(25, 2, np.int8), None, 0)
    bones = np.concatenate([rng.normal(size=(3, 3)), qt.normalize(rng.normal(size=(3, 4)))], axis=1)
    bones[2] = np.nan                       # not sent in this sample
    s.bones, s.blends = bones, np.array([i / 100, np.nan])
    return s


def _write(path, n=20, seed=0):
    rng = np.random.default_rng(seed)
    samples = [_rich(i, rng) for i in range(n)]
    with TakeWriter(path, "vmc", bones=BONES, blend_shapes=SHAPES) as w:
        for s in samples:
            w.append(s)
    return samples


def test_bones_and_blend_shapes_round_trip(tmp_path):
    path = tmp_path / "fingers.zztake"
    samples = _write(path)
    take = read_take(path)
    assert take.header["version"] == 2 and take.bone_names == BONES and take.blend_shape_names == SHAPES
    np.testing.assert_array_equal(take.bones, np.array([s.bones for s in samples], np.float32))
    np.testing.assert_array_equal(take.blends, np.array([s.blends for s in samples], np.float32))
    assert np.isnan(take.bones[:, 2]).all() and np.isnan(take.blends[:, 1]).all()


def test_played_back_the_samples_carry_them_and_blend_shapes_are_in_force(tmp_path):
    path = tmp_path / "fingers.zztake"
    samples = _write(path)
    source = TakeSource(path, speed=None, threaded=False, batch=100)
    source.start()
    got = source.refresh()
    assert len(got) == 20 and all(isinstance(s, RichSample) for s in got)
    np.testing.assert_allclose(got[5].bones[1], samples[5].bones[1], atol=1e-6)
    assert source.take_layout == {"bones": BONES, "blend_shapes": SHAPES}
    assert source.blends == {"Joy": pytest.approx(0.19)}         # the last sample's, NaN (not set) left out
    # recorded again from the playback, they are kept again
    again = tmp_path / "again.zztake"
    with TakeWriter(again, source.kind, **source.take_layout) as w:
        for s in got:
            w.append(s)
    np.testing.assert_array_equal(read_take(again).bones, read_take(path).bones)


def test_takes_without_extras_stay_version_1_and_old_takes_read(tmp_path):
    path = tmp_path / "plain.zztake"
    with TakeWriter(path, "kinect_v2") as w:
        w.append(PoseSample(0.0, np.zeros((25, 3))))
        w.append(RichSample.of_arrays(0.1, np.zeros((25, 3)), np.full(25, 2, np.int8), None, 0))  # extras ignored
    take = read_take(path)
    assert take.header["version"] == 1 and "bones" not in take.header and take.bones is None and take.blends is None
    old = read_take(REPO / "sample_assets" / "takes" / "sample_take.zztake")     # written before version 2
    assert old.header["version"] == 1 and len(old) > 100 and old.bones is None


def _rewrite_header(path, change):
    data = path.read_bytes()
    end = data.index(b"\n")
    header = json.loads(data[len(b"ZZTAKE "):end])
    change(header)
    path.write_bytes(b"ZZTAKE " + json.dumps(header).encode() + data[end:])


@pytest.mark.parametrize("change, message", [
    (lambda h: h.update(bones="Hips"), "'bones': not a list of names"),
    (lambda h: h.update(bones=["Hips", "Hips", "LeftEye"]), "a name comes twice"),
    (lambda h: h.update(blend_shapes=["Joy", ""]), "is not a name"),
    (lambda h: h.update(blend_shapes=["Joy", "x" * 65]), "is not a name"),
    (lambda h: h.update(bones=[f"b{i}" for i in range(300)]), "more than 256"),
    (lambda h: h.update(version=1), "names 'bones' but says version 1"),
    (lambda h: h.update(bones=["Hips", "LeftEye"]), "does not match 25 joints, 2 bones and 2 blend shapes"),
])
def test_a_malformed_header_is_refused_with_file_and_line(tmp_path, change, message):
    path = tmp_path / "bad.zztake"
    _write(path)
    _rewrite_header(path, change)
    with pytest.raises(ZZError, match=message) as err:
        read_take(path)
    assert err.value.path == str(path) and err.value.line == 1


@pytest.mark.parametrize("field, value, what", [("bone", np.inf, "bone"), ("blend", -np.inf, "blend-shape value"),
                                                ("rotation", 2.0, "bone")])
def test_a_malformed_extra_record_is_refused_naming_it(tmp_path, field, value, what):
    """A record rewritten with its CRC still right (so it is intact) but an infinite value or a
    rotation that is not a unit quaternion: refused, naming the file, the record and its byte."""
    import zlib

    from zzavatar_addon.takes.format import record_dtype
    path = tmp_path / "bad.zztake"
    _write(path)
    rd = record_dtype(25, False, len(BONES), len(SHAPES))
    data = bytearray(path.read_bytes())
    start = data.index(b"\n") + 1
    rec = np.frombuffer(data, dtype=rd, count=20, offset=start).copy()
    if field == "rotation":
        rec["bone"][7, 0, 3] = value
    elif field == "bone":
        rec["bone"][7, 1, 0] = value
    else:
        rec["blend"][7, 0] = value
    raw = bytearray(rec[7:8].tobytes())
    raw[-4:] = zlib.crc32(bytes(raw[:-4])).to_bytes(4, "little")
    at = start + 7 * rd.itemsize
    data[at:at + rd.itemsize] = raw
    path.write_bytes(bytes(data))
    with pytest.raises(ZZError, match=f"record 7 \\(byte {at}\\) holds a malformed {what}") as err:
        read_take(path)
    assert err.value.path == str(path)
