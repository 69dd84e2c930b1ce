"""Real depth frames of people (read as a sensor delivers them) and the check a depth image alone supports.

No joint positions come with real frames, so a skeleton is judged against the person's own
surface: each joint on or just behind it, the head near the top of the silhouette,
shoulders on their own sides and a plausible width apart, limb segments of human length."""

from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.skeleton import INDEX
from ..tracker.frames import DISPARITY, METRES, MILLIMETRES

WIDTH, HEIGHT = 640, 480
# (joint, metres from the nearest person point at most)
NEAR_SURFACE = {"HAND_LEFT": 0.08, "HAND_RIGHT": 0.08, "SHOULDER_LEFT": 0.12,
                "SHOULDER_RIGHT": 0.12, "ELBOW_LEFT": 0.12, "ELBOW_RIGHT": 0.12, "HEAD": 0.14}
SHOULDER_WIDTH = (0.22, 0.50)
UPPER_ARM = (0.18, 0.42)
FOREARM_HAND = (0.15, 0.50)
HEAD_TOP = 0.30              # m: the head joint lies this near the silhouette's top at most ...
HEAD_COLUMN = 0.2            # ... the top of the points this near it across
LEGS = ("HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT",
        "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT")
LEG_NEAR = 0.12              # m: a tracked knee, ankle or foot this near the person's points at most


def read_depth(path):
    """A depth frame from a file and its unit: a headerless 640x480 uint16 little-endian frame
    (millimetres, as libfreenect's millimetre mode and Skeltrack's test frames), a 16-bit PGM
    (raw 11-bit disparity, as libfreenect's fakenect recorder writes it), or an organised PCD
    point cloud (metres: its z values)."""
    path = Path(path)
    data = path.read_bytes()
    if data.startswith(b"# .PCD") or data.startswith(b"VERSION"):
        return read_pcd_depth(path), METRES
    if data.startswith(b"P5"):
        return read_pgm(data, path), DISPARITY
    if len(data) == WIDTH * HEIGHT * 2:
        return np.frombuffer(data, "<u2").reshape(HEIGHT, WIDTH).copy(), MILLIMETRES
    raise ZZError(f"not a depth frame this reader knows ({len(data)} bytes)", path)


def read_pgm(data, path=None):
    """A binary 16-bit PGM image (big-endian, as the format says) as (h, w) uint16."""
    fields, pos = [], 2
    while len(fields) < 3:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(int(data[pos:end]))
        pos = end
    w, h, top = fields
    if top < 256:
        raise ZZError("an 8-bit PGM holds no depth", path)
    return np.frombuffer(data[pos + 1:pos + 1 + 2 * w * h], ">u2").reshape(h, w).astype(np.uint16)


def _lzf_decompress(src, size):
    """LZF (liblzf) decompression, as PCD binary_compressed uses it."""
    out = bytearray()
    i, n = 0, len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:
            out += src[i:i + ctrl + 1]
            i += ctrl + 1
        else:
            length = ctrl >> 5
            ref = len(out) - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                length += src[i]
                i += 1
            ref -= src[i]
            i += 1
            for _ in range(length + 2):
                out.append(out[ref])
                ref += 1
    if len(out) != size:
        raise ZZError(f"LZF data gave {len(out)} bytes, expected {size}")
    return bytes(out)


def read_pcd_depth(path):
    """The z field (metres, 0 where NaN) of an organised PCD cloud as an (h, w) float32 image."""
    raw = Path(path).read_bytes()
    header, fields = {}, None
    pos = 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, value = line.partition(" ")
        header[key.upper()] = value.split()
        if key.upper() == "DATA":
            break
    fields = header["FIELDS"]
    sizes = [int(s) for s in header["SIZE"]]
    w, h = int(header["WIDTH"][0]), int(header["HEIGHT"][0])
    if h <= 1 or "z" not in fields or header["TYPE"][fields.index("z")] != "F":
        raise ZZError("the PCD cloud is not organised (height 1) or has no float z field", path)
    mode = header["DATA"][0]
    count = w * h
    k = fields.index("z")
    if mode == "binary_compressed":
        csize, usize = np.frombuffer(raw[pos:pos + 8], "<u4")
        body = _lzf_decompress(raw[pos + 8:pos + 8 + int(csize)], int(usize))
        offset = sum(sizes[:k]) * count               # field after field
        z = np.frombuffer(body[offset:offset + 4 * count], "<f4")
    elif mode == "binary":
        rec = np.dtype([(f"f{i}", f"<f{s}" if header["TYPE"][i] == "F" else f"<u{s}")
                        for i, s in enumerate(sizes)])
        z = np.frombuffer(raw[pos:pos + rec.itemsize * count], rec)[f"f{k}"].astype("<f4")
    elif mode == "ascii":
        vals = np.loadtxt(raw[pos:].decode().splitlines(), ndmin=2)
        z = vals[:, k].astype(np.float32)
    else:
        raise ZZError(f"PCD data mode {mode!r} is not read", path)
    z = np.nan_to_num(z.reshape(h, w).astype(np.float32), nan=0.0)
    return z


def person_points(depth_m, camera, near=0.3, far=4.6):
    """Camera-space points (N, 3) of every pixel with depth in a frame in metres."""
    v, u = np.nonzero((depth_m > near) & (depth_m < far))
    return camera.unproject(u, v, depth_m[v, u])


BEHIND = 0.3                 # m behind the user's chest: another person or the room


def check(sample, points, camera=None):
    """{joint or test: (passed, value)} for a skeleton against the frame's points: each joint
    must lie near the user's points and nearer them than anything BEHIND m behind the user.
    With the camera, a joint out of the picture passes when it is reported not tracked (its
    value is then None)."""
    out = {}
    p = sample.positions
    points, behind = _split_behind(sample, points)
    for name, limit in NEAR_SURFACE.items():
        if camera is not None and sample.states[INDEX[name]] == 0 and not _in_picture(camera, p[INDEX[name]]):
            out[name] = (True, None)
            continue
        d, nearest = _to_person(p[INDEX[name]], points, behind)
        out[name] = (nearest and d <= limit and sample.states[INDEX[name]] > 0, d)
    # the top of the silhouette above the head: the points beside it within a head's reach
    # (not the top of someone nearer, for a user behind another)
    hp = p[INDEX["HEAD"]]
    column = points[(np.abs(points[:, 0] - hp[0]) < HEAD_COLUMN) & (np.abs(points[:, 2] - hp[2]) < BEHIND)]
    top = float(np.max(column[:, 1])) if len(column) else -np.inf
    head_gap = top - p[INDEX["HEAD"], 1]
    out["head near the top"] = (0.0 <= head_gap <= HEAD_TOP, head_gap)
    width = float(np.linalg.norm(p[INDEX["SHOULDER_LEFT"]] - p[INDEX["SHOULDER_RIGHT"]]))
    out["shoulder width"] = (SHOULDER_WIDTH[0] <= width <= SHOULDER_WIDTH[1], width)
    # facing the sensor, the user's left is the sensor's right: camera x smaller
    sides = p[INDEX["SHOULDER_LEFT"], 0] < p[INDEX["SHOULDER_RIGHT"], 0]
    out["shoulders on their sides"] = (bool(sides), float(p[INDEX["SHOULDER_RIGHT"], 0] - p[INDEX["SHOULDER_LEFT"], 0]))
    for side in ("LEFT", "RIGHT"):
        upper = float(np.linalg.norm(p[INDEX[f"ELBOW_{side}"]] - p[INDEX[f"SHOULDER_{side}"]]))
        lower = float(np.linalg.norm(p[INDEX[f"WRIST_{side}"]] - p[INDEX[f"ELBOW_{side}"]])
                      + np.linalg.norm(p[INDEX[f"HAND_{side}"]] - p[INDEX[f"WRIST_{side}"]]))
        out[f"upper arm {side.lower()}"] = (UPPER_ARM[0] <= upper <= UPPER_ARM[1], upper)
        out[f"forearm and hand {side.lower()}"] = (FOREARM_HAND[0] <= lower <= FOREARM_HAND[1], lower)
    return out


def legs_check(sample, points, camera):
    """(passed, what) for the legs, as far as a depth image can tell: every knee, ankle and
    foot out of the picture (an upper-body view) reported not tracked, and every one reported
    tracked on the person's surface (a full-body view)."""
    p, bad, tracked = sample.positions, [], 0
    points, behind = _split_behind(sample, points)
    for name in LEGS:
        j = INDEX[name]
        if name.startswith("HIP") or sample.states[j] == 0:
            continue
        tracked += 1
        d, nearest = _to_person(p[j], points, behind)
        if not _in_picture(camera, p[j]):
            bad.append(f"{name.lower()} out of view")
        elif d > LEG_NEAR or not nearest:
            bad.append(f"{name.lower()} {d * 100:.0f} cm")
    if bad:
        return False, ", ".join(bad)
    return True, "tracked, on the surface" if tracked else "not tracked"


def _split_behind(sample, points):
    """The frame's points (N, 3) as (the user's side, those more than BEHIND m behind their chest)."""
    far = points[:, 2] > sample.positions[INDEX["TORSO"], 2] + BEHIND
    return points[~far], points[far]


def _to_person(q, points, behind):
    """A joint's distance to the nearest point on the user's side, and whether that is nearer
    than everything behind the user."""
    d = float(np.min(np.linalg.norm(points - q, axis=1)))
    return d, not len(behind) or float(np.min(np.linalg.norm(behind - q, axis=1))) > d


def _in_picture(camera, q):
    u, v = camera.project(q)
    return bool(0 <= u < camera.width and 0 <= v < camera.height)


def legs_not_tracked(sample):
    """True when every leg joint of an upper-body view is reported not tracked (state 0)."""
    return all(sample.states[INDEX[n]] == 0 for n in LEGS)
