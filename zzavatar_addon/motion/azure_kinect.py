"""Azure Kinect (and Orbbec Femto) body-tracking files: offline_processor's JSON and CSVs with a header row.

The Body Tracking SDK's 32 joints (core.joint_maps.AZURE_KINECT_JOINTS) are in the depth
camera's space: millimetres, x to the camera's right, y down, z away from it. Kinect camera
space has x to the sensor's left and y up, so a point maps as (-x, -y, z) / 1000 (half a turn
about z) and an orientation (w, x, y, z) as (w, -x, -y, z). Confidence levels (0 none, 1 low:
predicted, 2 medium, 3 high) become tracking states 0, 1, 2, 2. The template takes PELVIS
(WAIST), SPINE_NAVEL (ROOT), NECK (TORSO), between NECK and HEAD (NECK), HEAD, and the limbs by
name (HANDTIP as INDEX); the orientation at a template joint is its Azure joint's, the bone
ending there (as Kinect v2's). SPINE_CHEST, the clavicles, nose, eyes and ears are not used.

JSON, as the SDK sample offline_processor writes it: {"frames": [{"timestamp_usec",
"bodies": [{"body_id", "joint_positions": 32 x [x, y, z], "joint_orientations": 32 x
[w, x, y, z], optional "confidence_level" or "joint_confidence": 32 ints}]}]}. CSV: a header
row, then a row per body and frame: a timestamp column (…_usec, …_ms or seconds), an
optional body id, and per joint JOINT_x, JOINT_y, JOINT_z with optional JOINT_confidence and
JOINT_qw, JOINT_qx, JOINT_qy, JOINT_qz; ',' ';' or tab separated (';' with decimal commas).
"""

import json
import re
from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.files import read_text
from ..core.joint_maps import AZURE_KINECT_JOINTS
from ..core.skeleton import INDEX, JOINTS
from .sample import INFERRED, NOT_TRACKED, TRACKED

JOINT_COUNT = len(AZURE_KINECT_JOINTS)
_A = {n: i for i, n in enumerate(AZURE_KINECT_JOINTS)}
# template joint -> the Azure joints whose mean it is
TEMPLATE_FROM = {"WAIST": ("PELVIS",), "ROOT": ("SPINE_NAVEL",), "TORSO": ("NECK",), "NECK": ("NECK", "HEAD"),
                 "HEAD": ("HEAD",)}
for _side in ("LEFT", "RIGHT"):
    TEMPLATE_FROM.update({f"{j}_{_side}": (f"{j}_{_side}",) for j in
                          ("SHOULDER", "ELBOW", "WRIST", "HAND", "THUMB", "HIP", "KNEE", "ANKLE", "FOOT")})
    TEMPLATE_FROM[f"INDEX_{_side}"] = (f"HANDTIP_{_side}",)
_STATES = np.array([NOT_TRACKED, INFERRED, TRACKED, TRACKED], np.int8)


class AzureRecording:
    """Bodies per frame as rows: timestamps (N,) s, user ids (N,), and template positions (N, 25, 3) m,
    states (N, 25), orientations (N, 25, 4) in Kinect camera space."""

    def __init__(self, timestamps, user_ids, positions, states, orientations):
        self.timestamps, self.user_ids = timestamps, user_ids
        self.positions, self.states, self.orientations = positions, states, orientations

    def __len__(self):
        return len(self.timestamps)


def to_template(positions_mm, confidence=None, orientations=None):
    """Azure joints (N, 32, 3) mm [, confidence (N, 32), orientations (N, 32, 4)] -> template
    positions (N, 25, 3) m, states (N, 25), orientations (N, 25, 4), in Kinect camera space."""
    p = np.asarray(positions_mm, dtype=np.float64) * np.array([-1e-3, -1e-3, 1e-3])
    n = p.shape[0]
    conf = np.full((n, JOINT_COUNT), 2) if confidence is None else np.asarray(confidence).astype(int)
    out_p = np.empty((n, len(JOINTS), 3))
    out_s = np.empty((n, len(JOINTS)), np.int8)
    out_o = np.tile([1.0, 0.0, 0.0, 0.0], (n, len(JOINTS), 1))
    for name, parts in TEMPLATE_FROM.items():
        idx = [_A[a] for a in parts]
        j = INDEX[name]
        out_p[:, j] = p[:, idx].mean(axis=1)
        out_s[:, j] = _STATES[np.clip(conf[:, idx].min(axis=1), 0, 3)]
        if orientations is not None:
            out_o[:, j] = np.asarray(orientations, dtype=np.float64)[:, idx[-1]] * np.array([1.0, -1.0, -1.0, 1.0])
    return out_p, out_s, (out_o if orientations is not None else None)


def _check_times(times, users, lines, path):
    for uid in np.unique(users):
        rows = np.flatnonzero(users == uid)
        bad = np.flatnonzero(np.diff(times[rows]) <= 0)
        if bad.size:
            raise ZZError(f"timestamps of body {uid} must increase", path, lines[rows[bad[0] + 1]])


def _finite(values, what, path, line):
    a = np.asarray(values, dtype=np.float64)
    if not np.isfinite(a).all():
        raise ZZError(f"{what}: a value is not a finite number", path, line)
    return a


def read_azure_json(path):
    """Read an offline_processor JSON file into an AzureRecording (ZZError with file:line)."""
    path = Path(path)
    text = read_text(path, fallback=None)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ZZError(f"not JSON: {exc.msg}", path, exc.lineno) from None
    frames = data.get("frames") if isinstance(data, dict) else None
    if not isinstance(frames, list) or not frames:
        raise ZZError("no \"frames\" list: not an Azure Kinect body-tracking JSON (offline_processor's)", path, 1)
    frame_lines = _lines_of(text, '"timestamp_usec"')
    body_lines = _lines_of(text, '"joint_positions"')
    times, users, pos, conf, ori, lines = [], [], [], [], [], []
    body_no = 0
    for k, frame in enumerate(frames):
        fline = frame_lines[k] if k < len(frame_lines) else None
        if not isinstance(frame, dict) or not isinstance(frame.get("timestamp_usec"), (int, float)):
            raise ZZError(f"frame {k} has no timestamp_usec", path, fline)
        t = _finite([frame["timestamp_usec"]], f"frame {k}'s timestamp", path, fline)[0] * 1e-6
        for body in frame.get("bodies") or ():
            bline = body_lines[body_no] if body_no < len(body_lines) else fline
            body_no += 1
            joints = body.get("joint_positions") if isinstance(body, dict) else None
            if not isinstance(joints, list) or len(joints) != JOINT_COUNT:
                count = len(joints) if isinstance(joints, list) else 0
                raise ZZError(f"a body has {count} joint positions, the Azure Kinect's skeleton has {JOINT_COUNT}",
                              path, bline)
            p = _joint_array(joints, 3, "joint_positions", path, bline)
            o = body.get("joint_orientations")
            o = None if o is None else _joint_array(o, 4, "joint_orientations", path, bline)
            c = body.get("confidence_level", body.get("joint_confidence"))
            if c is not None:
                c = _joint_array([[v] for v in c] if isinstance(c, list) else c, 1, "confidence", path, bline)[:, 0]
                if np.any((c < 0) | (c > 3) | (c != np.round(c))):
                    raise ZZError("confidence levels must be 0, 1, 2 or 3", path, bline)
            times.append(t)
            users.append(int(body.get("body_id", 0)))
            pos.append(p)
            conf.append(c)
            ori.append(o)
            lines.append(bline)
    if not pos:
        raise ZZError("no bodies in any frame", path)
    has_o = all(o is not None for o in ori)
    has_c = all(c is not None for c in conf)
    times, users = np.array(times), np.array(users)
    _check_times(times, users, lines, path)
    p, s, o = to_template(np.array(pos), np.array(conf) if has_c else None, np.array(ori) if has_o else None)
    return AzureRecording(times, users, p, s, o)


def _joint_array(values, width, what, path, line):
    try:
        a = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ZZError(f"{what}: not {JOINT_COUNT} lists of {width} numbers", path, line) from None
    if a.shape != (JOINT_COUNT, width):
        raise ZZError(f"{what}: expected {JOINT_COUNT} x {width} numbers, got shape {a.shape}", path, line)
    return _finite(a, what, path, line)


def _lines_of(text, key):
    """The line number of each occurrence of `key`, in order."""
    out, line, pos = [], 1, 0
    for m in re.finditer(re.escape(key), text):
        line += text.count("\n", pos, m.start())
        pos = m.start()
        out.append(line)
    return out


def _key(name):
    return "".join(c for c in name.upper() if c.isalnum()).replace("NAVAL", "NAVEL")


_KEYS = {_key(n): n for n in AZURE_KINECT_JOINTS}
_FIELDS = {"X": 0, "Y": 1, "Z": 2, "CONFIDENCE": 3, "CONF": 3, "QW": 4, "QX": 5, "QY": 6, "QZ": 7}


def is_azure_header(line):
    """Whether a CSV line is a header naming Azure Kinect joints' columns."""
    return len(_header_columns(line)[1]) >= 3


def _header_columns(line):
    sep = max((";", ",", "\t"), key=line.count)
    names = [f.strip().strip('"') for f in line.strip().rstrip(sep).split(sep)]
    columns = {}
    for i, name in enumerate(names):
        parts = re.split(r"[_\s.\-]+", name.strip())
        if len(parts) < 2:
            continue
        field = parts[-1].upper()
        joint = _KEYS.get(_key("".join(parts[:-1])))
        if joint is not None and field in _FIELDS:
            columns[(joint, _FIELDS[field])] = i
    return sep, columns, names


def read_azure_csv(path):
    """Read an Azure Kinect body-tracking CSV with a header row into an AzureRecording (ZZError with file:line)."""
    path = Path(path)
    lines = read_text(path, fallback=None).splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise ZZError("the file is empty", path)
    sep, columns, names = _header_columns(lines[first])
    if not columns:
        raise ZZError("no header row naming the joints' columns (PELVIS_x, PELVIS_y, PELVIS_z, ... for the "
                      f"Azure Kinect's {JOINT_COUNT} joints)", path, first + 1)
    missing = [j for j in AZURE_KINECT_JOINTS if any((j, a) not in columns for a in range(3))]
    if missing:
        raise ZZError(f"the header names {JOINT_COUNT - len(missing)} joints' x, y, z, the Azure Kinect's skeleton "
                      f"has {JOINT_COUNT}; missing: {', '.join(missing[:4])}" + (" ..." if len(missing) > 4 else ""),
                      path, first + 1)
    lower = [n.lower() for n in names]
    tcol = next((i for i, n in enumerate(lower) if "time" in n), None)
    if tcol is None:
        raise ZZError("the header has no timestamp column", path, first + 1)
    scale = 1e-6 if "usec" in lower[tcol] or "_us" in lower[tcol] else 1e-3 if lower[tcol].endswith("ms") else 1.0
    bcol = next((i for i, n in enumerate(lower) if "body" in n), None)
    has_c = all((j, 3) in columns for j in AZURE_KINECT_JOINTS)
    has_o = all((j, a) in columns for j in AZURE_KINECT_JOINTS for a in range(4, 8))
    pos_idx = np.array([[columns[(j, a)] for a in range(3)] for j in AZURE_KINECT_JOINTS])
    times, users, pos, conf, ori, line_nos = [], [], [], [], [], []
    for no, line in enumerate(lines[first + 1:], first + 2):
        if not line.strip():
            continue
        fields = [f.strip() for f in line.strip().rstrip(sep).split(sep)]
        if len(fields) != len(names):
            raise ZZError(f"expected {len(names)} values as the header names, got {len(fields)}", path, no)
        try:
            values = np.array([float(f.replace(",", ".") if sep == ";" else f) for f in fields])
        except ValueError:
            raise ZZError("non-numeric value", path, no) from None
        _finite(values, "row", path, no)
        times.append(values[tcol] * scale)
        users.append(int(values[bcol]) if bcol is not None else 0)
        pos.append(values[pos_idx])
        if has_c:
            c = values[[columns[(j, 3)] for j in AZURE_KINECT_JOINTS]]
            if np.any((c < 0) | (c > 3) | (c != np.round(c))):
                raise ZZError("confidence levels must be 0, 1, 2 or 3", path, no)
            conf.append(c)
        if has_o:
            ori.append(values[[[columns[(j, a)] for a in range(4, 8)] for j in AZURE_KINECT_JOINTS]])
        line_nos.append(no)
    if not pos:
        raise ZZError("no rows after the header", path)
    times, users = np.array(times), np.array(users)
    _check_times(times, users, line_nos, path)
    p, s, o = to_template(np.array(pos), np.array(conf) if has_c else None, np.array(ori) if has_o else None)
    return AzureRecording(times, users, p, s, o)
