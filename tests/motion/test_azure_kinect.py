"""Azure Kinect body-tracking files: offline_processor's JSON and a CSV with a header row, written here
from a known skeleton and read back exactly; malformed files refused with file:line."""

import json

import numpy as np
import pytest

from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.core.joint_maps import AZURE_KINECT_JOINTS
from zzavatar_addon.core.skeleton import INDEX
from zzavatar_addon.motion.kinect_csv import read_kinect_csv
from zzavatar_addon.session.live import LiveSession
from zzavatar_addon.sources.factory import source_for_path
from zzavatar_addon.sources.files import KinectCsvSource

RNG = np.random.default_rng(14)
FRAMES = 6
A = {n: i for i, n in enumerate(AZURE_KINECT_JOINTS)}
# A known skeleton in the depth camera's millimetres (x right, y down, z away), moving a little
BASE = RNG.uniform(-600.0, 600.0, (32, 3)) + [0.0, 0.0, 2500.0]
POSITIONS = np.array([BASE + [10.0 * k, -5.0 * k, 3.0 * k] for k in range(FRAMES)])
CONFIDENCE = RNG.integers(0, 4, (FRAMES, 32))
ORIENT = RNG.normal(size=(FRAMES, 32, 4))
ORIENT /= np.linalg.norm(ORIENT, axis=-1, keepdims=True)
TIMES = 1_000_000 + 33_333 * np.arange(FRAMES)


def _expected(joint):
    """A template joint's expected camera-space metres from the Azure joints (half a turn about z)."""
    names = {"WAIST": ["PELVIS"], "ROOT": ["SPINE_NAVEL"], "TORSO": ["NECK"], "NECK": ["NECK", "HEAD"],
             "HEAD": ["HEAD"]}.get(joint) or [joint.replace("INDEX", "HANDTIP")]
    p = POSITIONS[:, [A[n] for n in names]].mean(axis=1)
    return np.stack([-p[:, 0], -p[:, 1], p[:, 2]], axis=-1) / 1000.0


def _json(path, frames=None, extra_body=False):
    doc = {"k4abt_sdk_version": "1.1.2", "source_file": "take.mkv", "joint_names": list(AZURE_KINECT_JOINTS),
           "frames": []}
    for k in range(FRAMES):
        bodies = [{"body_id": 1, "joint_positions": POSITIONS[k].tolist(),
                   "joint_orientations": ORIENT[k].tolist(), "confidence_level": CONFIDENCE[k].tolist()}]
        if extra_body:
            bodies.append({"body_id": 2, "joint_positions": (POSITIONS[k] + 500).tolist(),
                           "joint_orientations": ORIENT[k].tolist(), "confidence_level": CONFIDENCE[k].tolist()})
        doc["frames"].append({"timestamp_usec": int(TIMES[k]), "frame_id": k, "num_bodies": len(bodies),
                              "bodies": bodies})
    if frames is not None:
        frames(doc["frames"])
    path.write_text(json.dumps(doc, indent=2))
    return path


def _csv(path, sep=",", header=True, rows=None):
    head = ["timestamp_usec", "body_id"] + [f"{j}_{a}" for j in AZURE_KINECT_JOINTS
                                             for a in ("x", "y", "z", "confidence", "qw", "qx", "qy", "qz")]
    lines = [sep.join(head)] if header else []
    for k in range(FRAMES):
        values = [str(TIMES[k]), "1"]
        for j in range(32):
            values += [repr(float(v)) for v in POSITIONS[k, j]] + [str(CONFIDENCE[k, j])] + [repr(float(v)) for v in ORIENT[k, j]]
        if sep == ";":
            values = [v.replace(".", ",") for v in values]
        lines.append(sep.join(values))
    if rows is not None:
        rows(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("write", [lambda p: _json(p / "body.json"), lambda p: _csv(p / "body.csv"),
                                   lambda p: _csv(p / "semicolons.csv", sep=";")])
def test_known_skeleton_reads_back_exactly(write, tmp_path):
    path = write(tmp_path)
    source = source_for_path(path, threaded=False, speed=None, batch=100)
    rec = source.load()
    assert source.kind == "azure_kinect" and len(rec) == FRAMES
    np.testing.assert_allclose(rec.timestamps, TIMES * 1e-6)
    for joint in INDEX:
        np.testing.assert_allclose(rec.positions[:, INDEX[joint]], _expected(joint), atol=1e-12, err_msg=joint)
    # confidence 0 none, 1 low, 2 medium, 3 high -> not tracked, inferred, tracked, tracked
    conf = CONFIDENCE[:, A["ELBOW_LEFT"]]
    np.testing.assert_array_equal(rec.states[:, INDEX["ELBOW_LEFT"]], np.array([0, 1, 2, 2])[conf])
    both = np.minimum(CONFIDENCE[:, A["NECK"]], CONFIDENCE[:, A["HEAD"]])
    np.testing.assert_array_equal(rec.states[:, INDEX["NECK"]], np.array([0, 1, 2, 2])[both])
    q = ORIENT[:, A["KNEE_LEFT"]]
    np.testing.assert_allclose(rec.orientations[:, INDEX["KNEE_LEFT"]], q * [1, -1, -1, 1], atol=1e-12)
    assert set(rec.user_ids.tolist()) == {1}
    session = LiveSession(source)          # as play and the panel meet it
    session.start()
    assert len(session.source.refresh()) == FRAMES
    session.stop()


def test_two_bodies_are_two_users(tmp_path):
    rec = source_for_path(_json(tmp_path / "two.json", extra_body=True)).load()
    assert len(rec) == 2 * FRAMES and sorted(set(rec.user_ids.tolist())) == [1, 2]


def _line_of(path, text, nth=0):
    return [i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line][nth]


def test_malformed_json_is_refused_with_file_and_line(tmp_path):
    def fewer(frames):
        frames[3]["bodies"][0]["joint_positions"].pop()
    path = _json(tmp_path / "short.json", fewer)
    with pytest.raises(ZZError, match="31 joint positions, the Azure Kinect's skeleton has 32") as err:
        source_for_path(path).load()
    assert err.value.line == _line_of(path, '"joint_positions"', 3)

    def nan(frames):
        frames[2]["bodies"][0]["joint_positions"][5][1] = float("nan")
    path = _json(tmp_path / "nan.json", nan)
    with pytest.raises(ZZError, match="not a finite number") as err:
        source_for_path(path).load()
    assert err.value.line == _line_of(path, '"joint_positions"', 2)

    def back(frames):
        frames[4]["timestamp_usec"] = frames[3]["timestamp_usec"]
    path = _json(tmp_path / "back.json", back)
    with pytest.raises(ZZError, match="timestamps of body 1 must increase") as err:
        source_for_path(path).load()
    assert err.value.line == _line_of(path, '"joint_positions"', 4)
    (tmp_path / "other.json").write_text('{"people": []}')
    with pytest.raises(ZZError, match="not an Azure Kinect body-tracking JSON"):
        source_for_path(tmp_path / "other.json").load()


def test_malformed_csv_is_refused_with_file_and_line(tmp_path):
    path = _csv(tmp_path / "no_header.csv", header=False)
    with pytest.raises(ZZError, match="without a header row") as err:
        KinectCsvSource(path).load()
    assert err.value.line == 1

    def drop_joint(lines):
        head = lines[0].split(",")
        keep = [i for i, n in enumerate(head) if not n.startswith("EAR_RIGHT")]
        lines[:] = [",".join(line.split(",")[i] for i in keep) for line in lines]
    path = _csv(tmp_path / "31.csv", rows=drop_joint)
    with pytest.raises(ZZError, match="names 31 joints' x, y, z, the Azure Kinect's skeleton has 32") as err:
        KinectCsvSource(path).load()
    assert err.value.line == 1

    def nan(lines):
        f = lines[3].split(",")
        f[10] = "nan"
        lines[3] = ",".join(f)
    path = _csv(tmp_path / "nan.csv", rows=nan)
    with pytest.raises(ZZError, match="not a finite number") as err:
        KinectCsvSource(path).load()
    assert err.value.line == 4

    def back(lines):
        lines[5] = lines[5].replace(str(TIMES[4]), str(TIMES[2]), 1)
    path = _csv(tmp_path / "back.csv", rows=back)
    with pytest.raises(ZZError, match="must increase") as err:
        KinectCsvSource(path).load()
    assert err.value.line == 6

    def short_row(lines):
        lines[2] = lines[2].rsplit(",", 3)[0]
    path = _csv(tmp_path / "row.csv", rows=short_row)
    with pytest.raises(ZZError, match="as the header names") as err:
        KinectCsvSource(path).load()
    assert err.value.line == 3


def test_a_headerless_azure_csv_is_still_told_apart_from_a_kinect_v2_csv(tmp_path):
    path = tmp_path / "positions.csv"
    path.write_text("".join(",".join(f"{v:g}" for v in f.ravel()) + "\n" for f in POSITIONS))
    with pytest.raises(ZZError, match="Azure Kinect body-tracking CSV .* without a header row") as err:
        read_kinect_csv(path)
    assert err.value.line == 1
    odd = tmp_path / "odd.csv"
    odd.write_text("1,2,3\n")
    with pytest.raises(ZZError, match="expected 101 values"):
        read_kinect_csv(odd)
