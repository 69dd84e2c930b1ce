"""The pose sample passed from sensors to the solver: 25 template joints with tracking states."""

import numpy as np

from ..core.errors import ZZError
from ..core.skeleton import JOINTS

NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2
JOINT_COUNT = len(JOINTS)


class PoseSample:
    """One body at one instant, joints in template (Kinect v2 JointType) order.

    timestamp: seconds (float, any origin, increasing); positions: (25, 3) float64 metres in
    the sensor's camera space (Y-up, x to the sensor's left, z away from it) unless the
    caller converts; states: (25,) int8, 0 not tracked, 1 inferred, 2 tracked (a state-0
    joint's position is meaningless); orientations: (25, 4) w, x, y, z camera-space joint
    orientations (Kinect v2 convention: the orientation at joint J is the bone from J's
    parent to J, its Y axis along the bone) or None; user_id: the sensor's body id."""

    __slots__ = ("timestamp", "positions", "states", "orientations", "user_id")

    def __init__(self, timestamp, positions, states=None, orientations=None, user_id=0):
        self.timestamp = float(timestamp)
        self.positions = np.asarray(positions, dtype=np.float64).reshape(JOINT_COUNT, 3)
        if states is None:
            states = np.full(JOINT_COUNT, TRACKED, dtype=np.int8)
        self.states = np.asarray(states, dtype=np.int8).reshape(JOINT_COUNT)
        self.orientations = (None if orientations is None
                             else np.asarray(orientations, dtype=np.float64).reshape(JOINT_COUNT, 4))
        self.user_id = int(user_id)

    @classmethod
    def of_arrays(cls, timestamp, positions, states, orientations=None, user_id=0):
        """A sample from values already of the stored types and shapes (float, (25, 3) float64,
        (25,) int8, (25, 4) float64 or None, int), kept as they are: no checks, no copies."""
        s = object.__new__(cls)
        s.timestamp, s.positions, s.states, s.orientations, s.user_id = (
            timestamp, positions, states, orientations, user_id)
        return s

    def copy(self, **changes):
        """A copy with some fields replaced."""
        if len(changes) == 1 and "positions" in changes:
            positions = changes["positions"]
            if (type(positions) is np.ndarray and positions.dtype == np.float64
                    and positions.shape == (JOINT_COUNT, 3)):
                o = self.orientations
                return PoseSample.of_arrays(self.timestamp, positions, self.states.copy(),
                                            None if o is None else o.copy(), self.user_id)
        fields = {"timestamp": self.timestamp, "positions": self.positions.copy(),
                  "states": self.states.copy(),
                  "orientations": None if self.orientations is None else self.orientations.copy(),
                  "user_id": self.user_id}
        fields.update(changes)
        return PoseSample(**fields)

    @property
    def valid(self):
        """Boolean (25,): joints with a usable position (inferred or tracked)."""
        return self.states > NOT_TRACKED

    def __repr__(self):
        return (f"<PoseSample t={self.timestamp:.4f}s user {self.user_id}, "
                f"{int((self.states == TRACKED).sum())} tracked, "
                f"{int((self.states == INFERRED).sum())} inferred>")


class RichSample(PoseSample):
    """A PoseSample with what its sender gave beyond the template: its own bones (B, 7: world
    position xyz and rotation wxyz in the sample's space, NaN where not sent) and blend-shape
    values (S,; NaN where not set), in the order its source's `take_layout` names them."""

    __slots__ = ("bones", "blends")


def from_source(joint_map, positions, states=None, timestamp=0.0, orientations=None, user_id=0):
    """A PoseSample from a sensor's joints in its own order (a core.joint_maps.JointMap);
    template joints the sensor lacks get state 0 (not tracked) and position NaN."""
    positions = np.asarray(positions, dtype=np.float64)
    n = len(joint_map)
    if positions.shape != (n, 3):
        raise ZZError(f"{joint_map.kind}: expected {n} joint positions, got shape {positions.shape}")
    idx = np.asarray(joint_map.template_index)
    out_p = np.full((JOINT_COUNT, 3), np.nan)
    out_p[idx] = positions
    out_s = np.zeros(JOINT_COUNT, dtype=np.int8)
    out_s[idx] = TRACKED if states is None else np.asarray(states, dtype=np.int8).reshape(n)
    out_o = None
    if orientations is not None:
        orientations = np.asarray(orientations, dtype=np.float64).reshape(n, 4)
        out_o = np.tile([1.0, 0.0, 0.0, 0.0], (JOINT_COUNT, 1))
        out_o[idx] = orientations
    return PoseSample(timestamp, out_p, out_s, out_o, user_id)
