"""Synthetic Kinect v1 depth sequences: CMU motions on the template drive the sample humanoid mesh."""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cli import SAMPLES
from ..core.skeleton import INDEX, JOINTS
from ..tracker.camera import default_camera
from .obj_mesh import read_obj
from .render import kinect_raw, rasterize, room_depth
from .motion import PARENT, REST, ROOT, blend_rotations, fk, retarget

HUMANOID_OBJ = SAMPLES / "humanoid" / "humanoid.obj"
SENSOR_HEIGHT = 1.0
FPS = 30.0


class Avatar:
    """A mesh skinned to the template bones by its joint-named groups (linear blend)."""

    def __init__(self, path=HUMANOID_OBJ):
        mesh = read_obj(path)
        self.mesh = mesh
        self.faces = mesh.faces
        w = mesh.vertex_weights()
        keep = [g for g, n in enumerate(mesh.group_names) if n in INDEX and PARENT[INDEX[n]] >= 0
                and w[:, g].any()]
        self.joint = np.array([INDEX[mesh.group_names[g]] for g in keep])
        self.weights = w[:, keep]
        self.weights /= np.maximum(self.weights.sum(1, keepdims=True), 1e-12)
        self.parent = PARENT[self.joint]
        self.rest = mesh.vertices

    def pose(self, joints, rot):
        """Posed vertices (V, 3) for joint positions (25, 3) and bone rotations (25, 3, 3)."""
        r = rot[self.joint]                                       # (G, 3, 3)
        local = self.rest[None] - REST[self.parent][:, None]      # (G, V, 3)
        moved = joints[self.parent][:, None] + np.einsum("gab,gvb->gva", r, local)
        return np.einsum("vg,gva->va", self.weights, moved)


@dataclass
class Motion:
    """Root positions (F, 3) and bone rotations (F, 25, 3, 3) on the template, with a note."""

    name: str
    root: np.ndarray
    rot: np.ndarray
    note: str
    fps: float = FPS


def _load_points(bvh_name, shared_dir, seconds=None, start=0.0):
    from ..core.bvh_format import read_bvh
    from ..sources.bvh import bvh_to_template
    bvh = read_bvh(Path(shared_dir) / "bvh" / bvh_name)
    pts, _, _ = bvh_to_template(bvh, distance=0.0, sensor_height=SENSOR_HEIGHT)
    step = max(1, int(round(1.0 / (FPS * bvh.frame_time))))
    first = int(round(start / bvh.frame_time))
    pts = pts[first::step]
    if seconds is not None:
        pts = pts[:int(round(seconds * FPS))]
    return pts


def _place(root, rot, at, travel=1.0):
    """Move the motion so its first root stands at (x, z) = at, horizontal travel scaled."""
    root = root.copy()
    root[:, [0, 2]] = np.asarray(at, np.float64) + (root[:, [0, 2]] - root[:1, [0, 2]]) * travel
    return root, rot


def _pingpong(pts, frames):
    idx = np.arange(frames) % (2 * len(pts) - 2)
    idx = np.where(idx >= len(pts), 2 * len(pts) - 2 - idx, idx)
    return pts[idx]


def _travel(root, start_z, length):
    """A travelling root scaled to `length` m of horizontal path, starting at depth start_z."""
    root = root.copy()
    flat = root[:, [0, 2]] - root[:1, [0, 2]]
    k = length / max(float(np.linalg.norm(flat[-1])), 1e-6)
    root[:, [0, 2]] = flat * k + np.array([0.0, start_z])
    return root


def make_motion(name, shared_dir):
    """The named benchmark motions (see docs/benchmarks.md): walk, wave, jacks, jumps, leave."""
    floor = -SENSOR_HEIGHT
    if name == "walk":
        pts = _load_points("cmu_12_01_walk.bvh", shared_dir, start=0.1)
        root, rot = retarget(pts, floor)
        root = _travel(root, 3.5, 1.5)
        note = ("CMU 12_01 walk (from 0.1 s: frame 0 is the converter's T-pose), its 3.6 m path "
                "scaled to 1.5 m, walking from 3.5 m to 2.0 m")
    elif name == "jumps":
        pts = _load_points("cmu_01_01.bvh", shared_dir, seconds=5.5, start=0.5)
        root, rot = retarget(pts, floor)
        root, rot = _place(root, rot, (0.0, 3.5), travel=0.55)
        note = ("CMU 01_01 (forward jumps) 0.5-6 s (the take opens in a T-pose until 0.25 s), "
                "horizontal travel x0.55")
    elif name == "stand":
        pts = _pingpong(_load_points("cmu_01_01.bvh", shared_dir, seconds=1.4, start=0.5),
                        int(6 * FPS))
        root, rot = retarget(pts, floor)
        root, rot = _place(root, rot, (0.0, 2.8), travel=0.2)
        note = "CMU 01_01 standing 0.5-1.9 s played back and forth"
    elif name == "jacks":
        pts = _load_points("cmu_jumping_jacks_mixed_orders.bvh", shared_dir)
        root, rot = retarget(pts, floor)
        root, rot = _place(root, rot, (-0.1, 3.0))
        note = "CMU jumping jacks (AnimatedDrawings cmu1), all 125 frames"
    elif name in ("wave", "wave_late", "leave"):
        # the performer directs traffic and turns right round: these stretches face the sensor
        # within 45 degrees (both arms up at 0.8-2.4 s)
        # (frame 0, a T-pose, is the converter's: left out)
        first, length = {"wave": (0.05, 2.4), "wave_late": (23.8, 1.8), "leave": (0.05, 2.4)}[name]
        pts = _load_points("cmu_13_26_wave.bvh", shared_dir, seconds=length, start=first)
        if name == "leave":
            pts = _pingpong(pts, int(6 * FPS))
        root, rot = retarget(pts, floor)
        if name == "leave":
            root, rot = _place(root, rot, (0.0, 2.8), travel=0.3)
            t = np.arange(len(root)) / FPS
            # out to the side (x = +2.6 m) between 1.5 and 2.5 s, away until 3.5 s, back by 4.5 s
            s = np.clip(np.minimum(t - 1.5, 4.5 - t), 0.0, 1.0)
            root[:, 0] += 2.6 * (3 * s ** 2 - 2 * s ** 3)
            note = ("CMU 13_26 wave 0-2.4 s played back and forth, the body moving out of view "
                    "sideways (x +2.6 m) at 1.5-2.5 s, away until 3.5 s, back by 4.5 s")
        else:
            root, rot = _place(root, rot, (0.0, 2.6), travel=0.3)
            note = (f"CMU 13_26 'direct traffic, wave' {first:.1f}-{first + length:.1f} s, facing "
                    "the sensor within 45 deg: arms raised overhead; horizontal travel x0.3")
    else:
        raise ValueError(f"unknown motion {name!r}")
    return Motion(name, root, rot, note)


def with_start_pose(motion, hold=20, blend=15):
    """Prepend `hold` frames of T-pose (the template's rest) and `blend` frames into the motion."""
    root0 = motion.root[0]
    t_root = np.array([root0[0], -SENSOR_HEIGHT + REST[ROOT, 1], root0[2]])
    eye = np.tile(np.eye(3), (len(JOINTS), 1, 1))
    w = (np.arange(1, blend + 1) / (blend + 1))
    w = 3 * w ** 2 - 2 * w ** 3
    roots = [np.tile(t_root, (hold, 1)), t_root + w[:, None] * (root0 - t_root)]
    rots = [np.tile(eye, (hold, 1, 1, 1)), blend_rotations(eye[None], motion.rot[:1], w[:, None])]
    return Motion(motion.name, np.concatenate(roots + [motion.root]),
                  np.concatenate(rots + [motion.rot]), motion.note, motion.fps), hold + blend


@dataclass
class Sequence:
    """Raw depth frames (F, h, w) uint16, true joints (F, 25, 3), and how they were made."""

    name: str
    raw: np.ndarray
    truth: np.ndarray
    camera: object
    fps: float
    start: int
    info: dict = field(default_factory=dict)

    def save(self, path):
        np.savez_compressed(path, raw=self.raw, truth=self.truth, fps=self.fps, start=self.start,
                            camera=np.array([self.camera.fx, self.camera.fy, self.camera.cx,
                                             self.camera.cy]), name=self.name,
                            note=self.info.get("note", ""), scale=self.info.get("scale", 1.0))


def load_sequence(path):
    """A Sequence saved by Sequence.save."""
    from ..tracker.camera import Camera
    d = np.load(path)
    cam = Camera(*[float(x) for x in d["camera"]])
    return Sequence(str(d["name"]), d["raw"], d["truth"], cam, float(d["fps"]), int(d["start"]),
                    {"note": str(d["note"]), "scale": float(d["scale"])})


SCALES = {"stand": 0.9, "walk": 0.95, "jumps": 0.9, "jacks": 0.97, "wave": 0.92, "wave_late": 0.88, "leave": 0.93}


def joints_and_rotations(motion, scale):
    """True joints (F, 25, 3) of a motion on the template scaled about the floor, feet on the floor."""
    joints = fk(motion.root, motion.rot)
    floor = -SENSOR_HEIGHT
    low = np.minimum(joints[:, [INDEX["FOOT_LEFT"], INDEX["FOOT_RIGHT"]], 1].min(1),
                     joints[:, [INDEX["ANKLE_LEFT"], INDEX["ANKLE_RIGHT"]], 1].min(1) - 0.0856)
    joints[..., 1] += floor + REST[INDEX["FOOT_LEFT"], 1] - np.percentile(low, 10)
    pivot = joints[:, ROOT].copy()
    pivot[:, 1] = floor
    return pivot, joints


def render_sequence(name, shared_dir, frames=None, seed=0, camera=None, avatar=None,
                    scale=None, hold=0, blend=0, wall_z=4.6):
    """Render a named motion to Kinect v1 raw depth (cold start: no start pose unless hold
    and blend frames of T-pose are asked for); frames: first N only."""
    motion = make_motion(name, shared_dir)
    start = 0
    if hold or blend:
        motion, start = with_start_pose(motion, hold, blend)
    scale = SCALES.get(name, 1.0) if scale is None else scale
    seq = render_scene(name, [(motion, scale, (0.0, 0.0))], frames=frames, seed=seed,
                       camera=camera, avatar=avatar, wall_z=wall_z)
    seq.truth = seq.truth[:, 0]
    seq.start = start
    return seq


def render_scene(name, people, frames=None, seed=0, camera=None, avatar=None, wall_z=4.6,
                 sensor_height=SENSOR_HEIGHT, note=None, furniture=()):
    """Render several people (motion, scale, (dx, dz) offset) in one room to raw depth; the
    sensor stands sensor_height m above the floor; furniture: (vertices, triangles) meshes
    standing in the room. Truth (F, P, 25, 3)."""
    camera = camera or default_camera()
    avatar = avatar or Avatar()
    drop = sensor_height - SENSOR_HEIGHT
    tracks = []
    for motion, scale, (dx, dz) in people:
        pivot, joints = joints_and_rotations(motion, scale)
        shift = np.array([dx, -drop, dz])
        tracks.append((motion, scale, pivot + shift, joints + shift))
    n = min(len(tr[3]) for tr in tracks)
    n = n if frames is None else min(frames, n)
    rng = np.random.default_rng(seed)
    room = room_depth(camera, floor_y=-sensor_height, wall_z=wall_z)
    for verts, faces in furniture:
        room = rasterize(camera, verts, faces, zbuf=room)
    raw = np.empty((n, camera.height, camera.width), np.uint16)
    truth = np.empty((n, len(people), len(JOINTS), 3))
    for f in range(n):
        depth = room
        for p, (motion, scale, pivot, joints) in enumerate(tracks):
            verts = avatar.pose(joints[f], motion.rot[f])
            verts = pivot[f] + scale * (verts - pivot[f])
            truth[f, p] = pivot[f] + scale * (joints[f] - pivot[f])
            depth = rasterize(camera, verts, avatar.faces, zbuf=depth)
        raw[f] = kinect_raw(camera, depth, rng)
    notes = "; ".join(f"{m.note} (scale {s}, offset {o})" for m, s, o in people)
    return Sequence(name, raw, truth, camera, tracks[0][0].fps, 0,
                    {"note": note or notes, "scale": people[0][1]})


def upper_body(shared_dir, frames=None, seed=0):
    """The CMU wave seen close (1.3 m, the sensor at 1.4 m): head to hips, legs out of view."""
    motion = make_motion("wave", shared_dir)
    motion.root = motion.root.copy()
    motion.root[:, 2] += 1.3 - motion.root[0, 2]
    return render_scene("upper body", [(motion, 0.92, (0.0, 0.0))], frames=frames, seed=seed,
                        sensor_height=1.4, note="CMU 13_26 wave at 1.3 m, the sensor 1.4 m up: "
                        "head to hips in view")


def starting_at(name, shared_dir, z):
    """The named motion moved to start at x = 0, z m from the sensor."""
    m = make_motion(name, shared_dir)
    m.root = m.root.copy()
    m.root[:, 0] -= m.root[0, 0]
    m.root[:, 2] += z - m.root[0, 2]
    return m


def touching(shared_dir, count=2, frames=None, seed=0, apart=0.5):
    """Two or three people side by side at 2.8 m, shoulder to shoulder (centres 0.5 m apart)."""
    choices = [("wave", 0.92), ("stand", 0.9), ("wave_late", 0.88)]
    people = []
    for k in range(count):
        name, scale = choices[k]
        people.append((starting_at(name, shared_dir, 2.8), scale, ((k - (count - 1) / 2) * apart, 0.0)))
    return render_scene(f"{count} touching", people, frames=frames, seed=seed,
                        note=f"{count} people side by side at 2.8 m, centres {apart} m apart "
                        "(shoulders and arms touching): " + ", ".join(c[0] for c in choices[:count]))


def box(low, high):
    """Vertices and triangles of an axis-aligned box from corner low to corner high (m)."""
    v = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                  for z in (low[2], high[2])], float)
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
         (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, np.array(f)


# (motion, scale, x, z): people standing about a room at 2.0 to 3.4 m, the last two side by side
ROOM_PEOPLE = (("stand", 0.9, -0.75, 2.0), ("wave", 0.92, 0.1, 2.4), ("stand", 0.97, -0.75, 3.4),
               ("wave_late", 0.88, 0.85, 3.2), ("stand", 0.95, 1.35, 3.2))


def room(shared_dir, frames=None, seed=0):
    """Five people in a furnished room: one half hidden behind another, one turned side-on
    (CMU 13_26 at 23.8 s), the last two 0.5 m apart; a side wall, a table and a cabinet."""
    people = [(starting_at(name, shared_dir, z), scale, (x, 0.0)) for name, scale, x, z in ROOM_PEOPLE]
    floor = -SENSOR_HEIGHT
    furniture = (box((2.3, floor, 1.0), (2.5, 1.5, 4.6)),               # a side wall
                 box((-0.4, floor, 3.9), (0.5, floor + 0.75, 4.5)),      # a table by the back wall
                 box((-2.3, floor, 3.8), (-1.8, floor + 1.9, 4.4)))      # a tall cabinet
    return render_scene("room", people, frames=frames, seed=seed, furniture=furniture,
                        note="5 people in a furnished room at 2.0-3.4 m (one half hidden behind "
                        "another, one turned side-on, two side by side 0.5 m apart): "
                        + ", ".join(p[0] for p in ROOM_PEOPLE))
