"""Make sample_assets/takes/sample_take.zztake: a scripted 8 s performance as Kinect v2 joints.

    python scripts/make_sample_take.py [-o PATH] [--seed N]

The template skeleton is posed by forward kinematics from joint angles over time
(so bone lengths are constant up to noise): 0-3.3 s the right hand waves, 3.3-5.3 s
the performer turns 60 degrees and back (the far hand is inferred, its tip and
thumb lost), 5.3-8 s steps to the side and back. Kinect camera space metres, the
sensor 0.8 m above the floor, the performer 2.5 m in front of it facing it, 30 Hz
with timing jitter, tracking noise of 3 mm (8 mm at the hands, 20 mm when inferred)
and occasional inferred feet. Deterministic for a given seed.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from zzavatar_addon.core.skeleton import INDEX, JOINTS, template  # noqa: E402
from zzavatar_addon.takes.format import TakeWriter  # noqa: E402

RATE, DURATION, DISTANCE, SENSOR_HEIGHT = 30.0, 8.0, 2.5, 0.8
HANDS = ("WRIST", "HAND", "INDEX", "THUMB")
OUT = REPO / "sample_assets" / "takes" / "sample_take.zztake"


def rot(axis, angle):
    """Rotation matrices (N, 3, 3) about a coordinate axis 'x', 'y' or 'z'."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    a, b = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[..., 3 - a - b, 3 - a - b] = 1.0
    m[..., a, a], m[..., b, b], m[..., a, b], m[..., b, a] = c, c, -s, s
    return m


def bump(t, start, end):
    """0 before start, 1 after end, a smooth (cosine) ramp between."""
    x = np.clip((t - start) / (end - start), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def window(t, start, end, ramp=0.4):
    """1 between start and end, smooth ramps of `ramp` seconds in and out."""
    return bump(t, start, start + ramp) * (1.0 - bump(t, end - ramp, end))


def joint_angles(t):
    """Local rotations (N, 25, 3, 3), root yaw (N,) and root position (N, 3) over times t."""
    n = len(t)
    local = np.broadcast_to(np.eye(3), (n, 25, 3, 3)).copy()

    def turn(name, axis, angle):
        local[:, INDEX[name]] = local[:, INDEX[name]] @ rot(axis, angle)

    wave = window(t, 0.4, 3.3)
    step_out, step_back = window(t, 5.5, 6.3, 0.35), window(t, 6.9, 7.7, 0.35)
    down = np.radians(72.0)
    turn("SHOULDER_LEFT", "z", down + 0.05 * np.sin(2 * np.pi * 0.4 * t))
    turn("SHOULDER_RIGHT", "z", -down + wave * np.radians(72 + 40))
    turn("ELBOW_RIGHT", "z", wave * np.radians(60 + 28 * np.sin(2 * np.pi * 1.6 * t)))
    turn("ELBOW_LEFT", "x", np.radians(15.0) + 0.1 * step_out)
    turn("WRIST_RIGHT", "z", wave * np.radians(15 * np.sin(2 * np.pi * 1.6 * t - 0.6)))
    for side, sign in (("LEFT", -1.0), ("RIGHT", 1.0)):
        lift = step_out if side == "RIGHT" else step_back
        turn(f"HIP_{side}", "x", np.radians(28.0) * lift)
        turn(f"HIP_{side}", "z", sign * np.radians(8.0) * (step_out + step_back))
        turn(f"KNEE_{side}", "x", -np.radians(55.0) * lift)
        turn(f"ANKLE_{side}", "x", np.radians(20.0) * lift)
    turn("NECK", "x", np.radians(6.0) * np.sin(2 * np.pi * 0.25 * t))
    turn("TORSO", "z", np.radians(4.0) * (wave * np.sin(2 * np.pi * 0.8 * t)))
    yaw = np.radians(60.0) * (bump(t, 3.3, 4.3) - bump(t, 4.3, 5.3))
    shift = 0.3 * (bump(t, 5.5, 6.3) - bump(t, 6.9, 7.7))
    root = np.stack([shift, np.full(n, 1.26 - SENSOR_HEIGHT) + 0.004 * np.sin(2 * np.pi * 0.3 * t)
                     - 0.03 * (step_out + step_back), np.full(n, DISTANCE)], axis=-1)
    return local, yaw, root


def forward_kinematics(local, yaw, root):
    """Joint positions (N, 25, 3) of the template posed by local rotations under a root yaw."""
    skel = template()
    n = local.shape[0]
    glob = np.zeros((n, 25, 3, 3))
    pos = np.zeros((n, 25, 3))
    for j in skel.order:
        p = skel.parent_index[j]
        if p < 0:
            glob[:, j] = rot("y", yaw) @ local[:, j]
            pos[:, j] = root
        else:
            offset = skel.positions[j] - skel.positions[p]
            pos[:, j] = pos[:, p] + np.einsum("nab,b->na", glob[:, p], offset)
            glob[:, j] = glob[:, p] @ local[:, j]
    return pos


def performance(seed=2024):
    """Timestamps (N,), noisy positions (N, 25, 3) and states (N, 25) of the scripted take."""
    rng = np.random.default_rng(seed)
    count = int(DURATION * RATE)
    ideal = np.arange(count) / RATE
    t = ideal + rng.normal(0.0, 0.0015, count)
    t = np.maximum.accumulate(np.maximum(t, 0.0) + 1e-6 * np.arange(count))
    local, yaw, root = joint_angles(ideal)
    pos = forward_kinematics(local, yaw, root)
    states = np.full((count, 25), 2, dtype=np.int8)
    far = np.degrees(yaw)                       # positive yaw takes the left side away
    for name in HANDS + ("ELBOW",):
        states[far > 35, INDEX[f"{name}_LEFT"]] = 1
    for name in ("INDEX", "THUMB"):
        states[far > 48, INDEX[f"{name}_LEFT"]] = 0
    for foot in ("FOOT_LEFT", "FOOT_RIGHT", "ANKLE_LEFT", "ANKLE_RIGHT"):
        states[rng.random(count) < 0.04, INDEX[foot]] = 1
    sigma = np.full(25, 0.003)
    for name in HANDS:
        sigma[[INDEX[f"{name}_LEFT"], INDEX[f"{name}_RIGHT"]]] = 0.008
    sigma = np.where(states == 1, 0.02, sigma[None, :])
    pos = pos + rng.normal(size=pos.shape) * sigma[..., None]
    pos[states == 0] = np.nan
    return t, pos, states


def write(path=OUT, seed=2024):
    """Write the sample take; returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t, pos, states = performance(seed)
    meta = {"name": "sample_take", "generator": "scripts/make_sample_take.py", "seed": seed,
            "sensor_height": SENSOR_HEIGHT, "distance": DISTANCE,
            "performance": "wave (right hand), turn 60 degrees and back, step right and back"}
    with TakeWriter(path, "kinect_v2", JOINTS, meta=meta, overwrite=True,
                    created="2026-01-01T00:00:00+00:00") as w:
        for i in range(len(t)):
            w.append(timestamp=t[i], positions=pos[i], states=states[i], user_id=1)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(OUT))
    parser.add_argument("--seed", type=int, default=2024)
    args = parser.parse_args(argv)
    path = write(args.output, args.seed)
    print(f"{path}: {path.stat().st_size / 1024:.0f} KiB, {int(DURATION * RATE)} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main())
