"""One tracked person: body measurements, the pose fitted each frame, and joint states."""

from dataclasses import dataclass, replace

import numpy as np

from ..core.skeleton import INDEX, JOINTS
from ..core.vectors import norms
from ..motion.sample import INFERRED, NOT_TRACKED, TRACKED, PoseSample
from .body import CAP_A, CAP_B, CAPSULES, CAP_R, F, FIT_INDEX, PAIR_A, PAIR_B, PAIR_IS_BONE, BodyShape, full_skeleton
from .calibrate import detect_tpose, measure_radii, shape_from_tpose
from .detect import TEMPLATE_STATURE, body_axes, initial_pose
from .fit import FitJob, closest_on_capsules, fit_many

MAX_POINTS = 700            # points of the person the fit uses per frame
START_ITERATIONS = 8
TRACK_ITERATIONS = 4
TPOSE_EVERY = 5             # frames between looks for the optional T-pose calibration
LEARN_FRAMES = 12           # good frames over which the bone lengths are measured from the body
LEARN_LIMIT = 90            # frames after which the template's lengths (scaled) are kept
LEARN_INLIERS = 0.8         # a good frame: this share of the points within 5 cm of the model
LENGTH_RANGE = (0.9, 1.2)   # measured lengths kept within these shares of the scaled template's
LEARN_SPEED = 0.04          # m per frame the chest may move in a good frame
LOOSE_LENGTHS = 2.0         # bone-length sigma factor while they are being measured
PART_SIGMA = {"head": 0.05, "hand": 0.05, "elbow": 0.09, "shoulder": 0.1, "foot": 0.06,
              "knee": 0.09, "torso": 0.08}
SUPPORTED = 4               # points within 5 cm of a capsule for its joints to count as seen
HOLD_SECONDS = 0.5          # an unseen joint seen this recently is reported inferred
LOST_FRAMES = 15            # frames without a matching person before a user is dropped
SURFACE_BLOCK = 1024        # points measured to a body at once (256: 1.01-1.02x slower for two or three people)
MARGIN = 2                  # pixels: a joint this near the image border is not in the picture
STATURE_SAMPLES = 7         # statures measured on the body before the user grows to their median ...
STATURE_OFF = 0.1           # ... when it is this share above the user's

_KIND = {"HEAD": "head", "INDEX": "hand", "WRIST": "hand", "ELBOW": "elbow", "SHOULDER": "shoulder",
         "FOOT": "foot", "ANKLE": "foot", "KNEE": "knee", "TORSO": "torso", "NECK": "head"}


def _sigma(name):
    return PART_SIGMA[_KIND.get(name.split("_")[0], "torso")]


FIT_NAMES = tuple(F)
# while tracking only the extremities found pull (elbows and knees loosely; the torso's are
# guessed from a frontal view)
TORSO_SIGMA = 0.1           # m: the pull of the torso found on the torso while the user faces the sensor
_TRACKED_PARTS = {"head": 0.05, "hand": 0.05, "foot": 0.06, "elbow": 0.12, "knee": 0.12}
FACING_COS = np.cos(np.radians(50))   # turned further from the sensor, sides come from the prediction
LEG_ENDS = np.array([F[f"{j}_{s}"] for j in ("KNEE", "ANKLE", "FOOT") for s in ("LEFT", "RIGHT")])
FOLLOW_TORSO = 0.05         # m: a torso found this far from its prediction moves the whole prediction
DETECT_EVERY = 2            # frames between looks for the body parts while the fit explains the points
SKIP_QUALITY = 0.85         # ... this share of them
WELL_EXPLAINED = 1.0        # a fit as good as the user's usual one needs no second start
COST_EMA = 0.1              # the usual fit cost follows each frame's by this share
REPAIR_FAR = 0.08           # m from every capsule: a point the fit leaves unexplained
REPAIR_POINTS = 15          # unexplained points (of MAX_POINTS) within an arm's reach: the arm is lost
REDETECT = 0.2              # m: a limb found this far from where it was predicted is also fitted there
CHAINS = tuple(np.array([F[f"{j}_{s}"] for j in names]) for s in ("LEFT", "RIGHT")
               for names in (("SHOULDER", "ELBOW", "WRIST", "INDEX"), ("HIP", "KNEE", "ANKLE", "FOOT")))
_CAP_AB = np.concatenate([CAP_A, CAP_B])
SIGMAS = np.array([_sigma(n) for n in FIT_NAMES])
TRACK_SIGMAS = np.array([_TRACKED_PARTS.get(_KIND.get(n.split("_")[0], "torso"), np.inf)
                         if n != "NECK" else np.inf for n in FIT_NAMES])
FACING_SIGMAS = np.array([TORSO_SIGMA if n == "TORSO" or n.startswith("SHOULDER") else s
                          for n, s in zip(FIT_NAMES, TRACK_SIGMAS)])


def found_parts(scene, blob, up, lat):
    """The fitted joints (21, 3) placed from the blob's body parts, and which were found."""
    x, seen, _ = initial_pose(scene.find_parts(blob), up, lat)
    return x, seen


def _match_sides(x, seen, pred, left, right):
    """Swap a found pair of limbs (joints `left`, `right`) in place when swapped they lie
    nearer the predicted pose."""
    def cost(a, b):
        ok = seen[a]
        return float(np.linalg.norm(x[a][ok] - pred[b][ok], axis=1).sum()) if ok.any() else 0.0
    if cost(left, left) + cost(right, right) > cost(left, right) + cost(right, left):
        x[left], x[right] = x[right].copy(), x[left].copy()
        seen[left], seen[right] = seen[right].copy(), seen[left].copy()


def _inside(camera, x):
    """Joints (21,) projecting inside the picture, MARGIN pixels from its border."""
    uv = camera.project(x)
    return ((uv[:, 0] >= MARGIN) & (uv[:, 0] < camera.width - MARGIN) & (uv[:, 1] >= MARGIN)
            & (uv[:, 1] < camera.height - MARGIN) & (x[:, 2] > 0.3))


def _swap(*names):
    order = np.arange(len(F))
    for j in names:
        order[[F[f"{j}_LEFT"], F[f"{j}_RIGHT"]]] = F[f"{j}_RIGHT"], F[f"{j}_LEFT"]
    return order


_SWAP_LEGS = _swap("HIP", "KNEE", "ANKLE", "FOOT")
_SWAP_ARMS = _swap("SHOULDER", "ELBOW", "WRIST", "INDEX")


def _half_turned(x, up):
    """When the hips' left-right axis points against the shoulders' (across up): the joint
    order (21,) that swaps the side less turned to the sensor (the other faces it, as users
    do), else None."""
    _, lat = body_axes(up)
    hips = x[F["HIP_LEFT"]] - x[F["HIP_RIGHT"]]
    chest = x[F["SHOULDER_LEFT"]] - x[F["SHOULDER_RIGHT"]]
    if float(hips @ chest - (hips @ up) * (chest @ up)) >= 0.0:
        return None
    # facing the sensor, the user's left lies towards -lat
    facing = lambda v: -float(v @ lat) / max(float(np.linalg.norm(v)), 1e-9)   # noqa: E731
    return _SWAP_LEGS if facing(hips) < facing(chest) else _SWAP_ARMS


def _cost(stats):
    """How badly a fit explains the points: mean truncated distance, plus model parts seen
    against the background."""
    return float(np.mean(np.minimum(np.abs(stats["dist"]), 0.1))) + 0.02 * stats.get("outside", 0.0)



@dataclass
class Plan:
    """One user's fits for a frame (the first always, the others while no fit explains the
    points as usual) and the best so far: (cost, joints, support, stats)."""

    user: object
    blob: object
    jobs: list
    iterations: int
    seen: np.ndarray
    timestamp: float
    best: tuple = None


def update_users(plans, params, camera, floor=None):
    """Fit every user's points for this frame and take each one's best. A user's fits follow
    one another (see _fits); the users' are batched (fit_many), each user's next fit in the
    round after its last."""
    steps = [(p, _fits(p)) for p in plans]
    while steps:
        todo = []                         # (plan, its fits, FitJob, iterations)
        for p, fits in steps:
            step = next(fits, None)
            if step is not None:
                todo.append((p, fits) + step)
        for iters in sorted({it for *_, it in todo}):
            group = [(p, job) for p, _, job, it in todo if it == iters]
            for (p, _), fit in zip(group, fit_many([job for _, job in group], params, iters)):
                c = _cost(fit[2])
                if p.best is None or c < p.best[0]:
                    p.best = (c,) + fit
        steps = [(p, fits) for p, fits, *_ in todo]
    for p in plans:
        p.user.finish(p, camera, floor)


def _fits(p):
    """One user's fits this frame as (FitJob, iterations), each taken when the one before is
    done (p.best: the best so far): from the prediction; from the parts found, while the
    points are explained worse than usual; then each arm really lost reaching into the points
    the fit leaves unexplained (see User._arm_start), the left, then the right."""
    for job in p.jobs:
        if p.best is not None and p.best[0] < WELL_EXPLAINED * p.user.usual_cost:
            break                         # the prediction explains the points as usual: no second try
        yield job, p.iterations
    far = np.abs(p.best[3]["dist"]) > REPAIR_FAR
    if p.user.frames == 0 or far.sum() < REPAIR_POINTS:
        return
    q_far = p.jobs[0].q[far]
    for chain in (CHAINS[0], CHAINS[2]):
        start = p.user._arm_start(p.best[1], q_far, chain, p.seen)
        if start is not None:
            yield replace(p.jobs[0], x0=start), TRACK_ITERATIONS


class User:
    """A person the tracker follows, with a stable id while in view."""

    def __init__(self, user_id, x, seen, scale, up, timestamp):
        self.id = user_id
        self.shape = BodyShape(scale)
        self.scale = scale
        self.calibrated = False          # True once a T-pose measured the user
        self.legs_found = -np.inf        # when a leg was last found in the picture
        self.detected = 0                # the frame count when the parts were last looked for
        self.usual_cost = 0.0            # running mean of the fit cost (see _cost)
        self.x = x
        self.x_prev = x.copy()
        self.up = up
        self.frames = 0
        self.missed = 0
        self.length_samples = []
        self.last_seen = np.where(seen, timestamp, -np.inf)
        self.support = np.zeros(len(CAPSULES), np.int64)
        self.centre = None
        self.quality = 0.0
        self.statures = []               # the last statures measured on the body parts found
        self.off_head = 0                # detections in a row of a head far from the fitted one

    # ------------------------------------------------------------------ per frame
    def points(self, q):
        """Points for the fit: at most MAX_POINTS of q, spread evenly."""
        if len(q) > MAX_POINTS:
            q = q[np.linspace(0, len(q) - 1, MAX_POINTS).astype(np.int64)]
        return q

    def predicted(self):
        """This frame's joints (21, 3) predicted from the last two: half the last step again."""
        return self.x + 0.5 * (self.x - self.x_prev)

    def surface_distance(self, q):
        """Distance (N,) of points to the predicted body's nearest capsule surface."""
        x, r = self.predicted(), self.shape.radii[:, None]
        out = np.empty(len(q))
        for s in range(0, len(q), SURFACE_BLOCK):
            _, dist = closest_on_capsules(q[s:s + SURFACE_BLOCK], x)
            dist -= r
            np.min(np.abs(dist, out=dist), 0, out=out[s:s + SURFACE_BLOCK])
        return out

    def surface_bound(self, q):
        """A lower bound (N,) of surface_distance: the distance to the predicted joints' box,
        less the largest radius (every capsule's axis lies in that box)."""
        x = self.predicted()
        gap = np.maximum(np.maximum(x.min(0) - q, q - x.max(0)), 0.0)
        return np.sqrt(np.einsum("ij,ij->i", gap, gap)) - self.shape.radii.max()

    def targets(self, blob, up, lat, scene):
        """Soft targets from the body parts found in this frame: (indices, positions, sigmas),
        with the joints found and which were. While tracking, arms and legs are matched to
        the predicted ones (the left/right rule of a first frame fails on a turned body)."""
        if self.frames > 0 and self.quality >= SKIP_QUALITY and self.frames - self.detected < DETECT_EVERY:
            return None                   # tracking well: the parts are looked for every other frame
        self.detected = self.frames
        x, seen = found_parts(scene, blob, up, lat)
        sigmas = SIGMAS
        if self.frames > 0:
            pred = self.predicted()
            left = pred[F["SHOULDER_LEFT"]] - pred[F["SHOULDER_RIGHT"]]
            facing = -(left @ lat) / max(np.linalg.norm(left), 1e-9)
            if facing < FACING_COS:
                for a, b in ((CHAINS[0], CHAINS[2]), (CHAINS[1], CHAINS[3])):
                    _match_sides(x, seen, pred, a[1:], b[1:])
            # facing the sensor, the torso found (its core's centre line) holds the spine upright
            sigmas = TRACK_SIGMAS if facing < FACING_COS else FACING_SIGMAS
        idx = np.flatnonzero(seen & np.isfinite(sigmas))
        return (idx, x[idx], sigmas[idx]), x, seen

    def plan(self, blob, free, q, found, timestamp):
        """This frame's fits: from the predicted pose and, where the parts found in this frame
        disagree with it, also from them (the better fit wins: see update_users)."""
        if found is None:
            targets = x_found = None
            seen = np.zeros(len(F), bool)
        else:
            targets, x_found, seen = found
        if seen[LEG_ENDS].any():
            self.legs_found = timestamp
        loose = LOOSE_LENGTHS if self.learning else 1.0
        if self.frames == 0:
            pred, prior, iters = self.x, None, START_ITERATIONS
        else:
            pred = self.predicted()
            # the body goes where its torso was found (a fast step would leave the prior behind)
            if seen[F["TORSO"]]:
                shift = x_found[F["TORSO"]] - pred[F["TORSO"]]
                if np.linalg.norm(shift) > FOLLOW_TORSO:
                    pred = pred + shift
            prior, iters = pred, TRACK_ITERATIONS
        starts = [pred]
        if self.frames > 0 and x_found is not None:
            other = pred.copy()
            for chain in CHAINS:
                ends = chain[1:]
                ok = seen[ends]
                if ok.any() and np.linalg.norm(pred[ends][ok] - x_found[ends][ok], axis=1).max() > REDETECT:
                    other[ends] = x_found[ends]
            if not np.array_equal(other, pred):
                starts.append(other)
        jobs = [FitJob(x0, q, self.shape, prior, free, loose, targets) for x0 in starts]
        return Plan(self, blob, jobs, iters, seen, timestamp)

    def finish(self, plan, camera, floor=None):
        """Take the plan's best fit as this frame's pose."""
        best, q, blob, timestamp = plan.best, plan.jobs[0].q, plan.blob, plan.timestamp
        self.usual_cost += COST_EMA * (best[0] - self.usual_cost)
        _, x, support, st = best
        swap = _half_turned(x, self.up)
        if swap is not None:
            # no one turns the pelvis half round against the chest: the legs or the arms were
            # mistaken for the other side, and the fit never recovers from it alone
            x, self.x = x[swap], self.x[swap]
        self.x_prev, self.x = self.x, x
        self.support = support
        self.quality = st["inlier_share"]
        self.centre = blob.centre
        self.missed = 0
        self.frames += 1
        if self.learning:
            self._learn_shape(x, q, st, blob)
        if not self.calibrated and floor is not None and self.frames % TPOSE_EVERY == 1:
            self._calibrate(q, floor)
        self.inside = _inside(camera, x)
        self.last_seen[self._seen(support) & self.inside] = timestamp

    def _arm_start(self, x, far, chain, seen):
        """An arm really lost: many points the fit leaves unexplained (far), within the reach of
        an arm whose hand was not found this frame (a forearm held in front of the body is no
        extremity). The start (21, 3) that has that arm reach into those points, else None."""
        if seen[chain[3]]:
            return None
        shoulder = x[chain[0]]
        reach = np.linalg.norm(np.diff(x[chain], axis=0), axis=1).sum()
        near = norms(far - shoulder) < reach
        if near.sum() < REPAIR_POINTS:
            return None
        pts = far[near]
        # the hand at the unexplained points farthest from the shoulder, the elbow between
        tip = pts[np.argsort(norms(pts - shoulder))[-max(3, len(pts) // 5):]].mean(0)
        start = x.copy()
        lengths = np.linalg.norm(np.diff(x[chain], axis=0), axis=1)
        d = tip - shoulder
        dist = max(np.linalg.norm(d), 1e-6)
        u = d / dist
        side = np.cross(u, self.up)
        bend = side / max(np.linalg.norm(side), 1e-6)
        la, lb = lengths[0], lengths[1] + lengths[2]
        along = np.clip((la ** 2 - lb ** 2 + dist ** 2) / (2 * dist), 0.0, la)
        out = np.sqrt(max(la ** 2 - along ** 2, 0.0))
        start[chain[1]] = shoulder + u * along - bend * out
        start[chain[3]] = tip
        start[chain[2]] = tip + (start[chain[1]] - tip) * (lengths[2] / max(lb, 1e-6))
        return start

    def restart(self, x):
        """Fit again from joints x (21, 3) as on a first frame, keeping the id and the body's
        measurements (the fit was lost)."""
        self.x, self.x_prev = x.copy(), x.copy()
        self.frames = 0
        self.usual_cost = 0.0

    def measured_stature(self, stature):
        """A stature measured on this frame's body parts (the head found, the feet on the floor).
        A user started too small (half hidden by a neighbour, turned away) grows to the median
        of the last few and measures their bones again; never shrinks (a crouch measures short);
        a T-pose's measurement is kept. True when the user grew."""
        if self.calibrated:
            return False
        self.statures = self.statures[1 - STATURE_SAMPLES:] + [stature]
        scale = float(np.clip(np.median(self.statures) / TEMPLATE_STATURE, 0.6, 1.15))
        if len(self.statures) < STATURE_SAMPLES or scale <= self.scale * (1.0 + STATURE_OFF):
            return False
        ratio = scale / self.scale
        radii = self.shape.radii * ratio
        self.shape = BodyShape(scale)
        self.shape.radii = radii
        self.scale = scale
        self.length_samples = []
        self.statures = []
        # the pose grows about the torso (the fit then puts it on the points)
        centre = self.x[F["TORSO"]]
        self.x = centre + (self.x - centre) * ratio
        self.x_prev = centre + (self.x_prev - centre) * ratio
        return True

    def _calibrate(self, q, floor):
        """The optional T-pose calibration: stature and arm span measured when the user holds it."""
        m, _ = detect_tpose(q, floor)
        if m is None:
            return
        radii = self.shape.radii
        self.shape = shape_from_tpose(m)
        self.shape.radii = radii * self.shape.scale / max(self.scale, 1e-6)
        self.calibrated = True
        self.length_samples = []

    @property
    def learning(self):
        """True while the bone lengths are still being measured from the body."""
        return not self.calibrated and self.frames <= LEARN_LIMIT and len(self.length_samples) < LEARN_FRAMES

    def _learn_shape(self, x, q, st, blob):
        """Bone lengths and body radii measured from the fits of good frames: the whole torso in
        the picture, most points explained, the body not moving fast."""
        speed = np.linalg.norm(x[F["TORSO"]] - self.x_prev[F["TORSO"]])
        if blob.cut_at_side or st["inlier_share"] < LEARN_INLIERS or speed > LEARN_SPEED:
            return
        self.length_samples.append(np.linalg.norm(x[PAIR_A] - x[PAIR_B], axis=1))
        self.shape.radii = measure_radii(x, q, st["assign"], st["dist"], self.shape.radii,
                                         CAP_R * self.shape.scale)
        if len(self.length_samples) == LEARN_FRAMES:
            measured = np.median(self.length_samples, axis=0)
            rest = self.shape.lengths
            # limbs the fit saw keep their measured length, near the template's proportions
            # (a limb pointing at the sensor is measured short)
            lengths = np.clip(measured, LENGTH_RANGE[0] * rest, LENGTH_RANGE[1] * rest)
            seen = self.support > 0
            cap_seen = np.zeros(len(PAIR_A), bool)
            cap_seen[:len(CAPSULES)] = seen
            self.shape.lengths = np.where(cap_seen | ~PAIR_IS_BONE, lengths, rest)

    def _seen(self, support):
        joint_support = np.bincount(_CAP_AB, np.concatenate([support, support]), len(F))
        return joint_support >= SUPPORTED

    def sample(self, timestamp, camera):
        """The user's 25 joints and states as a PoseSample."""
        full = full_skeleton(self.x)
        fit_states = np.full(len(F), NOT_TRACKED, np.int8)
        recent = timestamp - self.last_seen <= HOLD_SECONDS
        fit_states[recent] = INFERRED
        # tracked: supported by this frame's points inside the picture; a joint outside it is
        # at most inferred (held from recent frames)
        fit_states[self._seen(self.support) & self.inside] = TRACKED
        # legs are in the picture when a foot or a knee was found in it lately; else (an
        # upper-body view) they are not tracked at all, whatever the fit put where
        if timestamp - self.legs_found > HOLD_SECONDS:
            for chain in CHAINS[1::2]:
                fit_states[chain] = NOT_TRACKED
        states = np.full(len(JOINTS), NOT_TRACKED, np.int8)
        states[FIT_INDEX] = fit_states
        for side in ("LEFT", "RIGHT"):
            tip, wrist = F[f"INDEX_{side}"], F[f"WRIST_{side}"]
            hand = fit_states[tip]
            if not self.inside[tip]:      # fingertips out of the picture, the palm may be in it
                hand = max(hand, min(fit_states[wrist], INFERRED))
            states[INDEX[f"HAND_{side}"]] = hand
            states[INDEX[f"THUMB_{side}"]] = min(hand, INFERRED)
        return PoseSample(timestamp, full, states, None, self.id)
