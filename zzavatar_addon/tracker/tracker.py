"""The depth-to-skeleton tracker: the people in each frame, each followed with a stable id."""

import numpy as np

from ..core.errors import ZZError
from .camera import default_camera
from .body import F
from .detect import body_axes, estimate_scale
from .fit import FitParams
from .freespace import FreeSpace
from .frames import to_metres
from .scene import Scene, box_gap
from .user import LOST_FRAMES, User, found_parts, update_users

MAX_USERS = 6
MATCH_DISTANCE = 0.45       # m across the floor between a user's last torso centre and a person's, to be the same
NEW_USER_APART = 0.35      # m between a new person's torso and every user's at least
MIN_LIMBS_TO_START = 2      # a new person needs a head, or two hands or feet, beside the torso
POOL_GAP = 0.05            # m between two users' boxes for their points to be shared out together
REFUSED_RETRY = 3           # frames before a person refused as a new user is looked at again ...
LOST_HEAD = 0.2             # m between a head found and the fitted one ...
LOST_DETECTIONS = 3         # ... on this many detections in a row: the fit is lost
REFUSED_NEAR = 0.1          # m: ... while their torso stays this near where it was refused


class Tracker:
    """Turns depth frames into PoseSamples, one per person in view (up to MAX_USERS), nearest first.

    process(depth, unit) takes raw 11-bit disparity ("disparity", the driver's frames),
    millimetres ("mm") or metres ("m"), at the camera's 640x480 or a subsampling of it.
    Nobody has to hold a start pose: a person is found from the first frame they are in."""

    def __init__(self, camera=None, max_users=MAX_USERS, seed=0, params=FitParams):
        self.camera = camera or default_camera()
        self.max_users = max_users
        self.params = params
        self.rng = np.random.default_rng(seed)
        self.scene = Scene(self.camera, rng=self.rng)
        self.users = {}
        self.status = "no user"
        self._keep = None
        self._refused = []          # (torso centre, scene frame, headed) of recent refusals

    def reset(self):
        """Forget every user, the floor and the background."""
        self.users = {}
        self.scene.reset()
        self.status = "no user"
        self._refused = []

    def process(self, depth, unit, timestamp=0.0, gravity=None):
        """Track one frame; returns a PoseSample per user seen in it, nearest first."""
        depth = np.asarray(depth)
        # only the pixels the scene looks at are converted (the whole frame is checked)
        step = max(1, depth.shape[1] // self.scene.work_width) if depth.ndim == 2 else 1
        z = to_metres(depth, unit, step=step)
        cam = self.camera
        h, w = depth.shape
        if cam.width % w or cam.width // w * h != cam.height:
            raise ZZError(f"depth frame of {w}x{h} pixels does not match the "
                          f"camera's {cam.width}x{cam.height} or a subsampling of it")
        view = self.scene.view(z)
        blobs = self.scene.people(view, gravity)
        up, lat = body_axes(self.scene.up())
        matched = self._match(blobs, up)
        shared = _shared_points(matched)
        followed = {blob.group for blob, user in matched if user is not None}
        # the users followed first, then the new ones (checked against this frame's fits)
        plans = []
        for new in (False, True):
            fitting = []
            for blob, user in matched:
                if (user is None) != new:
                    continue
                q = shared.get(id(user)) if user else None
                if user is None:
                    user = self._new_user(blob, up, lat, timestamp, touching=blob.group in followed)
                    if user is None:
                        continue
                if q is None:
                    q = user.points(blob.graph.points)
                found = user.targets(blob, up, lat, self.scene)
                if not new and found is not None:
                    self._check_lost(user, found)
                    # a user grown to the stature measured is fitted again from the parts found
                    # (a body fitted too small is often folded too)
                    stature = getattr(blob.parts, "stature", None)
                    if stature and user.measured_stature(stature):
                        user.restart(found[1])
                fitting.append(user.plan(blob, FreeSpace(view.camera, view.z, blob.mask), q, found, timestamp))
            update_users(fitting, self.params, view.camera, self.scene.floor)
            plans += fitting
        samples = [p.user.sample(timestamp, view.camera) for p in plans]
        # where people are is never learnt as background; while users just lost are kept,
        # neither is where they were last
        keep = np.zeros(view.z.shape, bool)
        for blob, user in matched:
            if user is not None or blob.headed:
                keep |= blob.mask
        if not keep.any() and self.users and self._keep is not None:
            keep = self._keep
        self._keep = keep
        self.scene.learn(view, keep)
        seen = {s.user_id for s in samples}
        for uid in list(self.users):
            if uid not in seen:
                self.users[uid].missed += 1
                if self.users[uid].missed > LOST_FRAMES:
                    del self.users[uid]
        samples.sort(key=lambda s: s.positions[1, 2])
        self.status = (f"tracking {len(samples)} user{'s' if len(samples) != 1 else ''}"
                       if samples else "no user")
        return samples

    def _check_lost(self, user, found):
        """Restart a user's fit from the parts found in this frame when a head was found far
        from the fitted one on LOST_DETECTIONS detections in a row: the fit folded into a
        wrong pose (the head down on the shoulders) that its own iterations never leave."""
        _, x, seen = found
        head = F["HEAD"]
        off = bool(seen[head]) and np.linalg.norm(user.predicted()[head] - x[head]) > LOST_HEAD
        user.off_head = user.off_head + 1 if off else 0
        if user.off_head >= LOST_DETECTIONS:
            user.restart(x)
            user.off_head = 0

    def _match(self, blobs, up):
        """(blob, user or None) pairs: each blob with the user whose torso was nearest, measured
        across the floor (an arm held across the body moves the torso's core up or down)."""
        pairs, free_users = [], dict(self.users)
        cand = []
        for bi, b in enumerate(blobs):
            for uid, u in free_users.items():
                if u.centre is not None:
                    off = b.centre - u.centre
                    cand.append((float(np.linalg.norm(off - up * (off @ up))), bi, uid))
        cand.sort()
        used_b, used_u, owner = set(), set(), {}
        for dist, bi, uid in cand:
            if dist > MATCH_DISTANCE or bi in used_b or uid in used_u:
                continue
            used_b.add(bi)
            used_u.add(uid)
            owner[bi] = self.users[uid]
        for bi, b in enumerate(blobs):
            pairs.append((b, owner.get(bi)))
        return pairs

    def _new_user(self, blob, up, lat, timestamp, touching=False):
        """A new user from a blob, else None (touching: the blob was split from a user's)."""
        if len(self.users) >= self.max_users:
            return None
        # a torso found beside a user already followed is part of them (a split of two people
        # touching can leave a core between them for a frame)
        for other in self.users.values():
            if np.linalg.norm(other.x[F["TORSO"]] - blob.centre) < NEW_USER_APART:
                return None
        # the body parts of a blob just refused (a wall's corner, a person half in the picture)
        # are not looked for again on every frame: they cost as much as tracking a user. One
        # touching a user is (its split from them changes as their fit settles).
        frame = self.scene.frames
        self._refused = [r for r in self._refused if frame - r[1] < REFUSED_RETRY]
        for centre, _, headed in self._refused:
            if not touching and np.linalg.norm(centre - blob.centre) < REFUSED_NEAR:
                blob.headed = headed
                return None
        user = self._start(blob, up, lat, timestamp)
        if user is None:
            self._refused.append((blob.centre, frame, blob.headed))
        return user

    def _start(self, blob, up, lat, timestamp):
        """A new user from a blob whose body parts make a person, else None."""
        self.scene.find_parts(blob)
        if not blob.headed:
            return None
        x, seen = found_parts(self.scene, blob, up, lat)
        found = sum(bool(seen[F[n]]) for n in ("INDEX_LEFT", "INDEX_RIGHT", "FOOT_LEFT", "FOOT_RIGHT"))
        if not seen[F["HEAD"]] and found < MIN_LIMBS_TO_START:
            return None
        # a person half out of the picture waits to be in: their size would be measured wrong
        if blob.cut_at_side:
            return None
        uid = next(i for i in range(1, self.max_users + 2) if i not in self.users)
        user = User(uid, x, seen, estimate_scale(blob.parts, up), up, timestamp)
        self.users[uid] = user
        return user


def _shared_points(matched):
    """For users whose blobs were split from one group (people touching) or whose boxes meet,
    their points shared out by the users' predicted bodies: each point to the nearest capsule
    surface. (A hand held in front of another person, its arm hidden behind them, is joined to
    that person's surface only: only the bodies tell whose it is.)"""
    followed = [(b, u) for b, u in matched if u is not None]
    label = [b.group for b, _ in followed]
    boxes = [(b.graph.points.min(0), b.graph.points.max(0)) for b, _ in followed]
    for i in range(len(followed)):
        for j in range(i):
            if label[i] != label[j] and box_gap(*boxes[i], *boxes[j]) < POOL_GAP:
                old_label = label[i]
                label = [label[j] if l == old_label else l for l in label]
    groups = {}
    for (blob, user), lab in zip(followed, label):
        groups.setdefault(lab, []).append((blob, user))
    out = {}
    for members in groups.values():
        if len(members) < 2:
            continue
        pts = np.concatenate([b.graph.points for b, _ in members])
        # each blob's points measured to its own user's body first; another body only where
        # it may be nearer (its box, less its largest radius, is nearer than that)
        dist = np.full((len(members), len(pts)), np.inf)
        start = 0
        for k, (b, u) in enumerate(members):
            end = start + len(b.graph.points)
            dist[k, start:end] = u.surface_distance(pts[start:end])
            start = end
        best = dist.min(0)
        for k, (_, u) in enumerate(members):
            need = np.flatnonzero(np.isinf(dist[k]) & (u.surface_bound(pts) <= best))
            dist[k, need] = u.surface_distance(pts[need])
        owner = np.argmin(dist, 0)
        for k, (_, u) in enumerate(members):
            out[id(u)] = u.points(pts[owner == k])
    return out

