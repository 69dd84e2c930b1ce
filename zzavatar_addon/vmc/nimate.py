"""NI mate's OSC skeleton (Delicode's Kinect tool): its 15 OpenNI joints onto the template.

What its published receivers (Delicode's Blender add-on, Unity and Cinema 4D plugins) and its
documentation establish: one plain OSC message per joint, the address naming the joint (NI
mate's "Full Skeleton" names, configurable; the default path of the left hand is
"/skeleton_left_hand", Delicode's example profile names it "Hand_L", with or without the
'/'), carrying 3 floats (position: "Basic"), 4 (orientation only) or 7 (position then
orientation: "Basic + Orientation"); "/NI_mate_sync" (or "NI_mate_sync") with one value ends
a frame. Positions are right-handed, Y up (the receivers turn them into Blender's and Unity's
axes accordingly), default port 7000. Not established: the unit and the direction of z (both
configurable in NI mate), so they are found from the first frame with the torso and both
shoulders: the power of ten that makes the shoulders 0.2-0.5 m apart, and z pointing away from
the sensor where the torso's z is positive (else the half turn about Y that makes it so).
Orientations are not used (their convention is not established). Names are looked up in a
fixed table (an unknown name allocates nothing) and never evaluated (Delicode's add-on runs
'@' and '?' addresses as Python: not here).
"""

import math

import numpy as np

from ..core.joint_maps import OPENNI
from ..motion.sample import from_source
from .receiver import Malformed, VmcParser, _floats

# OPENNI's joints (its order) -> NI mate's names: the default paths (the profile's
# skeleton_*_name keys) and those of Delicode's example profile (Unity's Bunny.nimate).
_NAMES = {"HEAD": ("skeleton_head", "Head"), "NECK": ("skeleton_neck", "Neck"),
          "TORSO": ("skeleton_torso", "Body")}
for _side, _s in (("LEFT", "L"), ("RIGHT", "R")):
    for _part in ("SHOULDER", "ELBOW", "HAND", "HIP", "KNEE", "FOOT"):
        _NAMES[f"{_side}_{_part}"] = (f"skeleton_{_side.lower()}_{_part.lower()}", f"{_part.capitalize()}_{_s}")
JOINT_LOOKUP = {name.lower(): OPENNI.source_names.index(joint) for joint, names in _NAMES.items() for name in names}
SYNC = "ni_mate_sync"
DEFAULT_PORT = 7000
TORSO, LEFT_SHOULDER, RIGHT_SHOULDER = (OPENNI.source_names.index(j) for j in ("TORSO", "LEFT_SHOULDER",
                                                                                "RIGHT_SHOULDER"))
SHOULDERS_APART = 0.35      # metres, about, between an adult's shoulder joints
UNITS = {1.0: "m", 0.1: "dm", 0.01: "cm", 0.001: "mm"}


class NiMateFrame:
    """One frame as received: joint positions (15, 3) in NI mate's axes and units, a sent mask."""

    __slots__ = ("positions", "sent", "blends", "arrival")

    def __init__(self, arrival=0.0):
        self.positions = np.full((len(OPENNI), 3), np.nan)
        self.sent = np.zeros(len(OPENNI), bool)
        self.blends = {}
        self.arrival = arrival


class NiMateParser(VmcParser):
    """NI mate's datagrams to frames and template samples, with VmcParser's checks and counts."""

    slashless = True
    extra_counts = ("unit", "turned")
    new_frame = NiMateFrame

    def __init__(self, **options):
        super().__init__(**options)
        self.unit = None        # metres per NI mate unit, once found
        self.turned = None      # whether z pointed towards the sensor (turned half about Y), once found

    def _check(self, message):
        address = message.address.lstrip("/").lower()
        params = message.params
        if address == SYNC:
            return lambda arrival: self.flush()
        index = JOINT_LOOKUP.get(address)
        if index is None:
            self.ignored += 1
            return None
        if len(params) == 4:                 # an orientation alone: not used
            self.ignored += 1
            return None
        if len(params) != 3 and len(params) < 7:
            raise Malformed("wrong arguments")
        values = _floats(params, 0, len(params))[:3]
        return lambda arrival: self._joint(index, values, arrival)

    def _joint(self, index, values, arrival):
        done = None
        if self._frame is not None and self._frame.sent[index]:
            done = self.flush()              # no sync between frames: a joint coming again starts the next
        frame = self._current(arrival)
        frame.positions[index] = values
        frame.sent[index] = True
        return done

    def sample(self, frame, timestamp, user_id=0):
        if not frame.sent[TORSO]:
            return None
        p = frame.positions
        if self.unit is None and frame.sent[[LEFT_SHOULDER, RIGHT_SHOULDER]].all():
            apart = float(np.linalg.norm(p[LEFT_SHOULDER] - p[RIGHT_SHOULDER]))
            if apart > 0:
                self.unit = 10.0 ** min(0, max(-3, round(math.log10(SHOULDERS_APART / apart))))
                self.turned = bool(p[TORSO, 2] < 0)
        if self.unit is None:
            return None
        positions = p * self.unit
        if self.turned:
            positions = positions * (-1.0, 1.0, -1.0)
        states = np.where(frame.sent, 2, 0).astype(np.int8)
        return from_source(OPENNI, positions, states, timestamp, None, user_id)

    def describe_units(self):
        """'units: cm, z towards the sensor' once found, else ''."""
        if self.unit is None:
            return ""
        return f"units: {UNITS.get(self.unit, self.unit)}, z {'towards' if self.turned else 'away from'} the sensor"
