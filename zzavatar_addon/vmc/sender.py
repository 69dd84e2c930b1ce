"""Send a performance as VMC (the Performer side): template samples solved onto a humanoid, OSC by python-osc.

Each sample is solved on the template (the default solver: rotations from the template's
near-T rest pose, which a VMC receiver's normalized humanoid shares). Per HumanBodyBone
the message carries its rotation relative to its parent (Unity's axes; rest rotations the
identity) and its head relative to its parent's as the solved pose puts it on the template's
proportions, so a receiver that applies rotations only (most do) and one that reads positions
too (ours) both follow. Root/Pos is the identity; the hips carry the user's displacement
from the first sample. Bundles stay under 1400 bytes; OK and T follow the bones each frame.
"""

import queue
import socket
import threading

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from ..core.queues import put_newest
from ..core.skeleton import INDEX, template
from ..motion import quaternions as qt
from ..motion.pose import Rig
from ..motion.solver_default import DefaultSolver
from .frames import to_unity_quaternion, unity_point

BUNDLE_LIMIT = 1400      # bytes: a datagram within one Ethernet frame

# (HumanBodyBone, its head: a template joint or the midpoint of two, the template bone whose
# rotation it takes (None: its parent's), its parent HumanBodyBone)
_OUT = [("Hips", "WAIST", "WAIST", None), ("Spine", "ROOT", "TORSO", "Hips"),
        ("Neck", "TORSO", "NECK", "Spine"), ("Head", "NECK", "HEAD", "Neck"),
        ("LeftEye", "HEAD", None, "Head"), ("RightEye", "HEAD", None, "Head")]
for _s, _k in (("Left", "LEFT"), ("Right", "RIGHT")):
    _OUT += [(f"{_s}UpperLeg", f"HIP_{_k}", f"KNEE_{_k}", "Hips"),
             (f"{_s}LowerLeg", f"KNEE_{_k}", f"ANKLE_{_k}", f"{_s}UpperLeg"),
             (f"{_s}Foot", f"ANKLE_{_k}", f"FOOT_{_k}", f"{_s}LowerLeg"),
             (f"{_s}Toes", f"FOOT_{_k}", None, f"{_s}Foot"),
             (f"{_s}Shoulder", "TORSO", f"SHOULDER_{_k}", "Spine"),
             (f"{_s}UpperArm", f"SHOULDER_{_k}", f"ELBOW_{_k}", f"{_s}Shoulder"),
             (f"{_s}LowerArm", f"ELBOW_{_k}", f"WRIST_{_k}", f"{_s}UpperArm"),
             (f"{_s}Hand", f"WRIST_{_k}", f"HAND_{_k}", f"{_s}LowerArm"),
             (f"{_s}MiddleProximal", f"HAND_{_k}", f"INDEX_{_k}", f"{_s}Hand"),
             (f"{_s}MiddleIntermediate", (f"HAND_{_k}", f"INDEX_{_k}"), None, f"{_s}MiddleProximal"),
             (f"{_s}MiddleDistal", f"INDEX_{_k}", None, f"{_s}MiddleIntermediate"),
             (f"{_s}ThumbProximal", f"HAND_{_k}", f"THUMB_{_k}", f"{_s}Hand"),
             (f"{_s}ThumbIntermediate", (f"HAND_{_k}", f"THUMB_{_k}"), None, f"{_s}ThumbProximal"),
             (f"{_s}ThumbDistal", f"THUMB_{_k}", None, f"{_s}ThumbIntermediate")]
SENT_BONES = tuple(name for name, _, _, _ in _OUT)


def _message(address, args):
    b = OscMessageBuilder(address=address)
    for a in args:
        b.add_arg(a)
    return b.build()


class VmcFrameBuilder:
    """Template PoseSamples (camera space) -> the VMC messages of one frame, solved on the template."""

    def __init__(self):
        self.skeleton = template()
        self.rig = Rig(self.skeleton)
        self.solver = DefaultSolver(self.skeleton)
        self.origin = None
        names = [n for n, _, _, _ in _OUT]
        self._parent = [names.index(p) if p is not None else -1 for _, _, _, p in _OUT]
        self._rot = []
        for i, (_, _, joint, _) in enumerate(_OUT):
            self._rot.append(INDEX[joint] if joint is not None else None)
        heads = []
        for _, head, _, _ in _OUT:
            heads.append([INDEX[h] for h in head] if isinstance(head, tuple) else [INDEX[head], INDEX[head]])
        self._heads = np.array(heads)

    def reset(self):
        self.solver.reset()
        self.origin = None

    def messages(self, sample, tracking=True, time=0.0):
        """[(address, args)] of one frame: Root/Pos, every bone's Bone/Pos, OK, T."""
        pose = self.solver.solve(sample)
        joints = self.rig.fk(pose.world, pose.translation)          # camera space, template lengths
        if self.origin is None:
            self.origin = joints[INDEX["WAIST"]].copy()
        joints = joints - self.origin + self.rig.rest[INDEX["WAIST"]]
        heads = unity_point(0.5 * (joints[self._heads[:, 0]] + joints[self._heads[:, 1]]))
        count = len(_OUT)
        world = np.empty((count, 4))
        for i in range(count):
            j = self._rot[i]
            world[i] = pose.world[j] if j is not None else world[self._parent[i]]
        world_unity = to_unity_quaternion(world)        # (x, y, z, w); qt wants w first
        w_first = world_unity[:, [3, 0, 1, 2]]
        out = [("/VMC/Ext/Root/Pos", ["root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])]
        for i, (name, _, _, _) in enumerate(_OUT):
            p = self._parent[i]
            if p < 0:
                local_p, local_q = heads[i], w_first[i]
            else:
                inv = qt.conj(w_first[p])
                local_p = qt.rotate(inv, heads[i] - heads[p])
                local_q = qt.normalize(qt.mul(inv, w_first[i]))
            out.append(("/VMC/Ext/Bone/Pos", [name, *map(float, local_p), float(local_q[1]), float(local_q[2]),
                                              float(local_q[3]), float(local_q[0])]))
        out.append(("/VMC/Ext/OK", [1, 3, 0, 1 if tracking else 0]))
        out.append(("/VMC/Ext/T", [float(time)]))
        return out


def packets(messages, limit=BUNDLE_LIMIT):
    """The messages as datagrams: bundles under `limit` bytes for the transforms, OK and T on their own."""
    out, bundle, size = [], None, 0
    tail = []
    for address, args in messages:
        msg = _message(address, args)
        if address in ("/VMC/Ext/OK", "/VMC/Ext/T"):
            tail.append(msg.dgram)
            continue
        if bundle is None or size + 4 + msg.size > limit:
            if bundle is not None:
                out.append(bundle.build().dgram)
            bundle, size = OscBundleBuilder(IMMEDIATELY), 16
        bundle.add_content(msg)
        size += 4 + msg.size
    if bundle is not None:
        out.append(bundle.build().dgram)
    return out + tail


class VmcSender:
    """Sends samples to a VMC receiver (Marionette) at host:port over UDP."""

    def __init__(self, host="127.0.0.1", port=39539):
        self.host, self.port = host, int(port)
        self.builder = VmcFrameBuilder()
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self.frames = 0
        self.datagrams = 0
        self.errors = 0          # datagrams the system refused (no receiver yet, network down)
        self._t0 = None

    @property
    def address(self):
        return f"{self.host}:{self.port}"

    def send(self, sample, tracking=True):
        """Solve and send one sample as a VMC frame."""
        if self._t0 is None:
            self._t0 = sample.timestamp
        for data in packets(self.builder.messages(sample, tracking, sample.timestamp - self._t0)):
            try:
                self._sock.sendto(data, (self.host, self.port))
                self.datagrams += 1
            except OSError:
                self.errors += 1
        self.frames += 1

    def close(self):
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class SenderThread:
    """A VmcSender in its own thread: the live session hands it the newest sample, never waits."""

    def __init__(self, sender):
        self.sender = sender
        self.queue = queue.Queue(maxsize=2)
        self.dropped = 0
        self.error = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="zzavatar-vmc-send", daemon=True)
        self._thread.start()

    @property
    def address(self):
        return self.sender.address

    def put(self, sample, tracking=True):
        self.dropped += put_newest(self.queue, (sample, tracking))

    def _run(self):
        while not self._stop.is_set():
            try:
                sample, tracking = self.queue.get(timeout=0.05)
            except queue.Empty:
                continue
            try:
                self.sender.send(sample, tracking)
            except Exception as exc:      # kept for the panel; the session goes on
                self.error = exc

    def close(self):
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.sender.close()
