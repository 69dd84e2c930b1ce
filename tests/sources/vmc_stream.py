"""A VMC stream made from a real BVH by the test's own maths, sent with python-osc's client (a sender we did not write).

The CMU performer (right-handed, Y up, facing +Z, left towards +X, cgspeed units) becomes
a Unity humanoid the way glTF importers make one: x negated (left-handed, still facing +Z,
left towards -X), each bone's rotation reflected as M R M (M = diag(-1, 1, 1)), in metres.
Each HumanBodyBone's local transform is taken relative to its nearest humanoid ancestor
(rest rotations the identity, as in a normalized VRM). The expected template joints in our
camera space are the BVH's own points turned half a turn about +Y (both frames are
right-handed; camera space has the performer facing -Z with the left towards -X), after
the root transform the stream sends.
"""

import time

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import UDPClient

from zzavatar_addon.core.bvh_format import read_bvh
from zzavatar_addon.core.skeleton import INDEX, JOINTS
from zzavatar_addon.motion import quaternions as qt

CMU_UNIT = 0.0254 / 0.45
M = np.diag([-1.0, 1.0, 1.0])

# (HumanBodyBone, CMU joint, its head or its End Site, the humanoid bone it hangs from). CMU's
# zero-length joints (LowerBack, Spine1's children, LeftFingerBase, LThumb's head) are not
# bones of their own: Neck sits at Spine1's head, the middle finger at LeftHandIndex1.
CMU_BONES = [("Hips", "Hips", "head", None), ("Spine", "Spine", "head", "Hips"),
             ("Neck", "Neck", "head", "Spine"), ("Head", "Head", "head", "Neck"),
             ("LeftEye", "Head", "end", "Head"), ("RightEye", "Head", "end", "Head")]
for _s, _c in (("Left", "L"), ("Right", "R")):
    CMU_BONES += [(f"{_s}UpperLeg", f"{_s}UpLeg", "head", "Hips"),
                  (f"{_s}LowerLeg", f"{_s}Leg", "head", f"{_s}UpperLeg"),
                  (f"{_s}Foot", f"{_s}Foot", "head", f"{_s}LowerLeg"),
                  (f"{_s}Toes", f"{_s}ToeBase", "head", f"{_s}Foot"),
                  (f"{_s}Shoulder", f"{_s}Shoulder", "head", "Spine"),
                  (f"{_s}UpperArm", f"{_s}Arm", "head", f"{_s}Shoulder"),
                  (f"{_s}LowerArm", f"{_s}ForeArm", "head", f"{_s}UpperArm"),
                  (f"{_s}Hand", f"{_s}Hand", "head", f"{_s}LowerArm"),
                  (f"{_s}MiddleProximal", f"{_s}HandIndex1", "head", f"{_s}Hand"),
                  (f"{_s}MiddleDistal", f"{_s}HandIndex1", "end", f"{_s}MiddleProximal"),
                  (f"{_s}ThumbProximal", f"{_c}Thumb", "head", f"{_s}Hand"),
                  (f"{_s}ThumbDistal", f"{_c}Thumb", "end", f"{_s}ThumbProximal")]

# Template joint -> the HumanBodyBone whose head it is expected at (HEAD: the eyes, both at the head's top).
EXPECTED_AT = {"WAIST": "Hips", "ROOT": "Spine", "TORSO": "Neck", "NECK": "Head", "HEAD": "LeftEye"}
for _s, _k in (("Left", "LEFT"), ("Right", "RIGHT")):
    EXPECTED_AT.update({f"SHOULDER_{_k}": f"{_s}UpperArm", f"ELBOW_{_k}": f"{_s}LowerArm",
                        f"WRIST_{_k}": f"{_s}Hand", f"HAND_{_k}": f"{_s}MiddleProximal",
                        f"INDEX_{_k}": f"{_s}MiddleDistal", f"THUMB_{_k}": f"{_s}ThumbDistal",
                        f"HIP_{_k}": f"{_s}UpperLeg", f"KNEE_{_k}": f"{_s}LowerLeg",
                        f"ANKLE_{_k}": f"{_s}Foot", f"FOOT_{_k}": f"{_s}Toes"})

ROOT_POSITION = np.array([0.4, 0.0, 1.2])        # Unity metres
ROOT_YAW = np.radians(30.0)


def _yaw_matrix(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _xyzw(m):
    """Unity's (x, y, z, w) of a rotation matrix."""
    w, x, y, z = qt.from_matrix(m)
    return [float(x), float(y), float(z), float(w)]


class BvhStream:
    """Per frame the VMC messages (address, args) and the expected template joints (25, 3) in camera space."""

    def __init__(self, path, frames=None, root=True):
        bvh = read_bvh(path)
        heads, rots, ends = bvh.fk()
        if frames is not None:
            heads, rots, ends = heads[frames], rots[frames], ends[frames]
        self.frame_time = bvh.frame_time * (frames.step or 1 if isinstance(frames, slice) else 1)
        idx = bvh.index
        count = heads.shape[0]
        root_r = _yaw_matrix(ROOT_YAW) if root else np.eye(3)
        root_p = ROOT_POSITION if root else np.zeros(3)
        world_p, world_r = {}, {}
        for name, joint, where, _ in CMU_BONES:
            i = idx[joint]
            p = heads[:, i] if where == "head" else ends[:, i]
            world_p[name] = (p @ M.T) * CMU_UNIT                         # Unity, root space
            world_r[name] = M @ rots[:, i] @ M          # an End Site turns with its joint
        self.messages = []
        for f in range(count):
            msgs = [("/VMC/Ext/Root/Pos", ["root", *map(float, root_p), *_xyzw(root_r)])]
            for name, _, where, parent in CMU_BONES:
                if parent is None:
                    lp, lr = world_p[name][f], world_r[name][f]
                else:
                    pr = world_r[parent][f]
                    lp = pr.T @ (world_p[name][f] - world_p[parent][f])
                    lr = pr.T @ world_r[name][f]
                msgs.append(("/VMC/Ext/Bone/Pos", [name, *map(float, lp), *_xyzw(lr)]))
            msgs.append(("/VMC/Ext/OK", [1, 3, 0, 1]))
            msgs.append(("/VMC/Ext/T", [float(f * bvh.frame_time)]))
            self.messages.append(msgs)
        # Expected: the BVH's points after the root transform, half a turn about +Y.
        half_turn = np.diag([-1.0, 1.0, -1.0])
        self.expected = np.full((count, len(JOINTS), 3), np.nan)
        for joint, bone in EXPECTED_AT.items():
            unity = root_p + world_p[bone] @ root_r.T
            bvh_frame = unity @ M.T                                       # back to the BVH's axes
            self.expected[:, INDEX[joint]] = bvh_frame @ half_turn.T

    def __len__(self):
        return len(self.messages)


def datagrams(messages, limit=1400):
    """One frame's messages as python-osc bundles under `limit` bytes, then OK and T as plain messages."""
    bundles, tail, bundle, size = [], [], None, 0
    for address, args in messages:
        b = OscMessageBuilder(address=address)
        for a in args:
            b.add_arg(a)
        msg = b.build()
        if address in ("/VMC/Ext/OK", "/VMC/Ext/T"):
            tail.append(msg)
            continue
        if bundle is None or size + msg.size + 4 > limit:
            if bundle is not None:
                bundles.append(bundle.build())
            bundle, size = OscBundleBuilder(IMMEDIATELY), 16
        bundle.add_content(msg)
        size += msg.size + 4
    if bundle is not None:
        bundles.append(bundle.build())
    return bundles + tail


def send(stream, port, host="127.0.0.1", pause=0.001, frames=None, source=None, window=16):
    """Send frames of a BvhStream with python-osc's UDP client, pausing between frames. With the
    receiving `source`, no more than `window` frames ahead of what it has received: UDP drops
    what a receiver slowed by a loaded machine has no room for, and accuracy tests want every frame."""
    client = UDPClient(host, port)
    start = None if source is None else source.stats.received
    try:
        for k, f in enumerate(range(len(stream)) if frames is None else frames):
            if source is not None:
                end = time.monotonic() + 5.0
                while source.stats.received - start < k - window and time.monotonic() < end:
                    time.sleep(0.001)
            for content in datagrams(stream.messages[f]):
                client.send(content)
            time.sleep(pause)
    finally:
        client.close()


def wait_for(source, count, timeout=10.0):
    """Refresh a source until `count` samples came (or the timeout); returns them."""
    got = []
    end = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < end:
        got += source.refresh()
        time.sleep(0.002)
    return got


class Background:
    """Sends a BvhStream's frames at `fps` in a thread (looping) until stopped; extra messages
    (address, args) go after each frame."""

    def __init__(self, stream, port, fps=30.0, extra=(), host="127.0.0.1"):
        import threading
        self.stream, self.port, self.period, self.extra, self.host = stream, port, 1.0 / fps, list(extra), host
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5.0)

    def _run(self):
        client = UDPClient(self.host, self.port)
        extra = datagrams(self.extra + [("/VMC/Ext/T", [0.0])])[:-1] if self.extra else []
        try:
            next_time = time.monotonic()
            while not self._stop.is_set():
                for content in datagrams(self.stream.messages[self.sent % len(self.stream)]) + extra:
                    client.send(content)
                self.sent += 1
                next_time += self.period
                self._stop.wait(max(0.0, next_time - time.monotonic()))
        finally:
            client.close()
