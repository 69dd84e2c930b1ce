"""Reader for Kinect v2 body recordings as CSV: 100 ns timestamp, then 25 x (x, y, z, state)."""

from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.files import read_text
from ..core.joint_maps import AZURE_KINECT_JOINTS
from .sample import JOINT_COUNT, PoseSample

TICKS_PER_SECOND = 1e7
WIDTH = 1 + 4 * JOINT_COUNT

# Lines of 32 joints as Azure Kinect recorders write them: per joint a position (3), with a
# confidence (4), an orientation (7) or both (8), after up to two fields (timestamp, body index).
_AZURE_WIDTHS = {32 * per_joint + lead for per_joint in (3, 4, 7, 8) for lead in (0, 1, 2)}
# Joints a Kinect v2 header would not name: with three of them, a header is Azure Kinect's.
_AZURE_ONLY = {"PELVIS", "SPINENAVEL", "SPINECHEST", "CLAVICLELEFT", "CLAVICLERIGHT", "NOSE",
               "EYELEFT", "EYERIGHT", "EARLEFT", "EARRIGHT"}
_AZURE_NAMES = sorted((n.replace("_", "") for n in AZURE_KINECT_JOINTS), key=len, reverse=True)


class KinectRecording:
    """A whole recording as arrays: times (F,) s from the first frame, positions (F, 25, 3),
    states (F, 25) int8, and the first raw timestamp in 100 ns ticks."""

    def __init__(self, times, positions, states, start_ticks=0, path=None):
        self.times = np.asarray(times, dtype=np.float64)
        self.positions = np.asarray(positions, dtype=np.float64)
        self.states = np.asarray(states, dtype=np.int8)
        self.start_ticks = int(start_ticks)
        self.path = path

    def __len__(self):
        return len(self.times)

    def sample(self, i, user_id=0):
        """Frame i as a PoseSample."""
        return PoseSample(self.times[i], self.positions[i], self.states[i], None, user_id)

    def samples(self, user_id=0):
        """Every frame as a PoseSample, in order."""
        return [self.sample(i, user_id) for i in range(len(self))]


def read_kinect_csv(path):
    """Read a Kinect v2 joints CSV (one line per frame; a trailing comma is allowed)."""
    path = Path(path)
    text = read_text(path, fallback=None)
    rows = []
    width = WIDTH
    for no, line in enumerate(text.splitlines(), 1):
        fields = [f.strip() for f in line.strip().split(",")]
        if fields and fields[-1] == "":
            fields.pop()
        if not fields:
            continue
        try:
            if len(fields) != width:
                raise ZZError(f"expected {width} values (timestamp and 25 x (x, y, z, state)), "
                              f"got {len(fields)}", path, no)
            try:
                values = [float(f) for f in fields]
            except ValueError:
                raise ZZError("non-numeric value", path, no) from None
        except ZZError:
            other = None if rows else other_layout(line)
            if other:
                raise ZZError(other, path, no) from None
            raise
        if not all(np.isfinite(values)):
            raise ZZError("value is not finite", path, no)
        states = values[4::4]
        if any(s not in (0.0, 1.0, 2.0) for s in states):
            raise ZZError("tracking state must be 0, 1 or 2", path, no)
        rows.append(values)
    if not rows:
        raise ZZError("no frames", path)
    data = np.array(rows)
    ticks = data[:, 0]
    if np.any(np.diff(ticks) <= 0):
        bad = int(np.flatnonzero(np.diff(ticks) <= 0)[0]) + 2
        raise ZZError("timestamps must increase", path, bad)
    joints = data[:, 1:].reshape(-1, JOINT_COUNT, 4)
    return KinectRecording((ticks - ticks[0]) / TICKS_PER_SECOND, joints[..., :3],
                           joints[..., 3].astype(np.int8), int(ticks[0]), path)


def other_layout(line):
    """What a CSV's first line says the file is when it is not Kinect v2 joints, or None."""
    sep = max((";", ",", "\t"), key=line.count)
    fields = [f.strip() for f in line.strip().rstrip(sep).split(sep)]
    named = set()
    for field in fields:
        key = "".join(c for c in field.upper() if c.isalnum()).replace("NAVAL", "NAVEL")
        hit = next((n for n in _AZURE_NAMES if n in key), None)
        if hit:
            named.add(hit)
    by_header = len(named & _AZURE_ONLY) >= 3
    if not (by_header or len(fields) in _AZURE_WIDTHS):
        return None
    how = "by its header" if by_header else f"by its {len(fields)} values a line"
    sep = {";": "';'", ",": "','", "\t": "tab"}[sep]
    if by_header:
        return (f"an Azure Kinect body-tracking CSV (32 joints, {sep}-separated, known {how}): play it "
                f"as a CSV source, which reads it (motion.azure_kinect), not as a Kinect v2 CSV")
    return (f"an Azure Kinect body-tracking CSV (32 joints, {sep}-separated, known {how}) without a header "
            f"row: add one naming each joint's columns (timestamp_usec, PELVIS_x, PELVIS_y, PELVIS_z, ...) "
            f"to read it; a Kinect v2 CSV has {WIDTH} comma-separated values a line (timestamp and "
            f"25 x (x, y, z, state))")
