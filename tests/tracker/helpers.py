"""Small rendered scenes for the tracker tests (the sample humanoid: no shared data needed)."""

import numpy as np

from zzavatar_addon.core.skeleton import INDEX, JOINTS
from zzavatar_addon.evaluation.motion import fk
from zzavatar_addon.evaluation.render import kinect_raw, rasterize, room_depth
from zzavatar_addon.evaluation.synthetic import SENSOR_HEIGHT, Avatar, box
from zzavatar_addon.tracker.camera import default_camera
from zzavatar_addon.tracker.rotations import rot_axis

_AVATAR = []


def avatar():
    if not _AVATAR:
        _AVATAR.append(Avatar())
    return _AVATAR[0]


def arms_down(degrees=75):
    """Bone rotations (25, 3, 3) of the template with both arms turned down from the T-pose."""
    rot = np.tile(np.eye(3), (len(JOINTS), 1, 1))
    for side, sgn in (("LEFT", 1.0), ("RIGHT", -1.0)):
        r = rot_axis(np.array([0, 0, 1.0]), sgn * np.radians(degrees))
        for j in ("ELBOW", "WRIST", "HAND", "INDEX", "THUMB"):
            rot[INDEX[f"{j}_{side}"]] = r
    return rot


def scene_frame(people, seed=0, sensor_height=SENSOR_HEIGHT, extra=None, wall_z=4.6, room=True):
    """Raw depth (480, 640) of people [(x, z, scale, rot or None)] standing in a room (or in
    nothing: room=False), their true joints (P, 25, 3) and the depth of the people alone."""
    cam = default_camera()
    room = (room_depth(cam, floor_y=-sensor_height, wall_z=wall_z) if room
            else np.full((cam.height, cam.width), np.inf, np.float32))
    if extra is not None:
        room = rasterize(cam, extra[0], extra[1], zbuf=room)
    body = np.full(room.shape, np.inf, np.float32)
    truths = []
    for x, z, scale, rot in people:
        rot = np.tile(np.eye(3), (len(JOINTS), 1, 1)) if rot is None else rot
        root = np.array([[x, -sensor_height + 1.26, z]])
        joints = fk(root, rot[None])[0]
        pivot = np.array([x, -sensor_height, z])
        verts = pivot + scale * (avatar().pose(joints, rot) - pivot)
        truths.append(pivot + scale * (joints - pivot))
        body = rasterize(cam, verts, avatar().faces, zbuf=body)
    raw = kinect_raw(cam, np.minimum(room, body), np.random.default_rng(seed))
    return raw, np.array(truths), body


def rest_pose_frame(x=0.0, z=2.8, scale=0.9, rot=None, seed=0, extra=None, person=True,
                    wall_z=4.6):
    """Raw depth, true joints (25, 3) and the person-only depth of one humanoid in a pose."""
    raw, truth, body = scene_frame([(x, z, scale, rot)] if person else [], seed, extra=extra,
                                   wall_z=wall_z)
    return raw, (truth[0] if person else None), body


def box_mesh(centre, size):
    """Vertices and triangles of an axis-aligned box of `size` about `centre`."""
    c = np.asarray(centre, float)
    s = np.asarray(size, float) / 2
    return box(c - s, c + s)


def note_frames(source, frames):
    """{timestamp: index in frames} of the depth frames a KinectPoseSource hands its tracker,
    noted as they are submitted (None for a frame that arrived changed)."""
    index = {np.ascontiguousarray(f).tobytes(): i for i, f in enumerate(frames)}
    frame_of, submit = {}, source.worker.submit

    def noting(depth, timestamp):
        frame_of[timestamp] = index.get(np.ascontiguousarray(depth).tobytes())
        submit(depth, timestamp)
    source.worker.submit = noting
    return frame_of


def back_and_forth(seq):
    """A sequence's depth frames played forwards then backwards (the emulator loops them: no jump
    where the loop closes, however many frames a loaded machine makes the tracker skip), with
    the true joints of each."""
    order = list(range(len(seq.raw))) + list(range(len(seq.raw) - 2, 0, -1))
    return [seq.raw[k] for k in order], seq.truth[order]
