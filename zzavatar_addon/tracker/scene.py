"""The people in a depth frame: points on a working grid, the floor, a learned background,
connected components, and the components split into one blob per person."""

from dataclasses import dataclass

import numpy as np

from .floor import fit_floor_ransac, floor_from_gravity
from ..core.geodesic import first_node_order, min_labels, roots
from ..core.quantiles import median, percentiles
from ..core.vectors import norms
from .graph import SurfaceGraph, fill_holes, inner
from .detect import CORE_DEPTH, body_axes, find_parts, label_limbs

WORK_WIDTH = 160            # pixels per row the scene is analysed at (160x120)
NEAR, FAR_RANGE = 0.4, 4.6  # metres: where a Kinect v1 sees people
FLOOR_MARGIN = 0.05         # m above the floor plane: still floor
FLOOR_EVERY = 30            # frames between floor fits
FLOOR_RETRY = 5             # ... while none is found (a close, upper-body view may never show one)
FLOOR_DRAWS = 6             # RANSAC draws on the first frame, while none is found
GRAPH_NODES = 2600          # a blob larger than this is analysed on every other pixel
MIN_BLOB = 0.03             # m^2 of surface: smaller components are noise or fragments ...
LIMB_AREA = 0.12            # ... and smaller ones without a torso's core (an arm cut off by a depth jump)
FRAGMENT_MIN = 0.0015       # m^2: a fragment at least this big may be a hand or a forearm
FRAGMENT_BLOB_SAMPLES, FRAGMENT_SAMPLES = 400, 40   # points compared between a blob and a fragment
OCCLUDED_GAP, OCCLUDED_DEPTH = 0.3, 0.3   # m: parts of one person cut apart by an occluder
OCCLUDED_RISE = 0.3         # m: ... the upper part's middle this far above the lower's
FRAGMENT_GAP = 0.3          # m: a fragment this close to a blob is part of it (a hand in front)
TORSO_SHARE, TORSO_APART = 0.15, 0.3  # another torso: this share of the largest, this far beside it
TORSO_WIDTH = 0.75          # m: a torso's core is never wider (a wall's, a sofa's is)
TORSO_AREA = 0.004          # m^2 of torso core: a person's torso (a head's core is far smaller)
NARROW_CORE = 0.05          # m from the edges: the core of a torso too narrow for CORE_DEPTH's
PERSON_HEIGHT = (0.25, 2.4) # m: the vertical extent of a person's visible part
NO_PERSON_KEPT = 15         # frames a group that held no person is passed over while it stays the same:
SAME_GROUP = (0.03, 2, 0.03)  # its pixel count within 3 %, its box within 2 pixels, its median depth within 3 cm
BELOW_FLOOR, BELOW_SHARE = 0.08, 0.02   # a floor has under 2 % of the points 8 cm below it
STANDS = 0.15               # m: a foot this near the floor stands on it
HEAD_CROWN = 0.03           # m from the head's last geodesic band to the top of the head
PLANE_TOL, PLANE_TOL_Z2 = 0.02, 0.004   # m (+ per m^2 of depth): points this near a plane lie on it
PLANAR = 0.9                # share of points within 3 cm of one plane: a wall or a door


@dataclass
class View:
    """One frame on the working grid: depth (h, w) metres, points (h, w, 3), valid pixels."""

    camera: object
    z: np.ndarray
    points: np.ndarray
    valid: np.ndarray


@dataclass
class Blob:
    """One person's pixels: the mask on the working grid and the surface graph over them."""

    mask: np.ndarray
    graph: SurfaceGraph
    border: np.ndarray          # (n,) graph nodes on the image border
    step: int                   # working-grid pixels per graph pixel
    core: np.ndarray            # graph nodes of the torso core
    centre: np.ndarray          # the torso core's mean point (m)
    parts: object = None        # detect.Parts: its limbs, once the blob is taken for a person
    headed: bool = False        # a head was found (or the torso leaves the picture at the top)
    group: int = 0              # blobs split from one connected group (people touching) share it
    geodesic: tuple = None      # (distances, predecessors) from the core, when the split has them

    @property
    def cut_at_side(self):
        """True when the torso core reaches the picture's left or right border."""
        xs = self.graph.xs[self.core]
        return bool((xs == 0).any() or (xs == self.graph.shape[1] - 1).any())


def max_link(z, focal):
    """Longest link (m) between neighbouring pixels of one surface at depth z."""
    return 0.04 + 3.5 * z / focal


def label_components(mask, points, max_step):
    """Connected components (labels (h, w), -1 off the mask) of mask pixels whose 4-neighbours
    lie within max_step (h, w) metres, and their count."""
    h, w = mask.shape
    idx = np.full(mask.shape, -1, np.int64)
    nodes = np.flatnonzero(mask.ravel())
    idx.ravel()[nodes] = np.arange(len(nodes))
    if not len(nodes):
        return idx, 0
    edges_a, edges_b = [], []
    for sl_a, sl_b in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
                       ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):
        both = mask[sl_a] & mask[sl_b]
        close = norms(points[sl_a] - points[sl_b]) < max_step[sl_a]
        e = both & close
        edges_a.append(idx[sl_a][e])
        edges_b.append(idx[sl_b][e])
    lab = min_labels(len(nodes), np.concatenate(edges_a), np.concatenate(edges_b))
    comp = first_node_order(lab)
    out = np.full(mask.shape, -1, np.int64)
    out.ravel()[nodes] = comp
    return out, int(comp.max()) + 1


class Scene:
    """Finds the people in depth frames; keeps the floor and the background between frames."""

    def __init__(self, camera, work_width=WORK_WIDTH, rng=None, learn_background=True):
        self.base_camera = camera
        self.work_width = work_width
        self.rng = rng or np.random.default_rng(0)
        self.floor = None
        self.frames = 0
        self.learn_background = learn_background
        self.background = None
        self._rays = None
        self._no_person = []    # (signature, frame last analysed) of the last frame's groups without a person

    def reset(self):
        """Forget the floor and the background."""
        self.floor = None
        self.background = None
        self.frames = 0
        self._no_person = []

    # ------------------------------------------------------------------ the grid
    def view(self, z):
        """The working-grid View of a depth image in metres at the camera's resolution or a
        subsampling of it."""
        cam = self.base_camera
        step_in = max(1, cam.width // z.shape[1])
        step = max(1, z.shape[1] // self.work_width)
        cam = cam.subsampled(step_in).subsampled(step)
        z = fill_holes(np.ascontiguousarray(z[::step, ::step]))
        if self._rays is None or self._rays[0] != cam:
            self._rays = (cam, cam.rays())
        rays = self._rays[1]
        pts = np.empty(z.shape + (3,), np.float32)
        pts[..., 0] = rays[..., 0] * z
        pts[..., 1] = rays[..., 1] * z
        pts[..., 2] = z
        valid = (z > NEAR) & (z < FAR_RANGE)
        return View(cam, z, pts, valid)

    def up(self):
        """The scene's up direction in camera axes (the floor's normal, else the camera's y)."""
        return np.array([0.0, 1.0, 0.0]) if self.floor is None else self.floor[0]

    def height(self, points):
        """Height of points above the floor (None without a floor)."""
        if self.floor is None:
            return None
        n, d = self.floor
        return points @ n + d

    def _update_floor(self, view, gravity):
        h = view.z.shape[0]
        low = view.points[h // 3:][view.valid[h // 3:]].astype(np.float64)
        # a room full of legs and furniture can leave RANSAC's draw without the floor (or with a
        # tilted plane through it): on a first frame, drawn again at once rather than
        # FLOOR_RETRY frames later (a close, upper-body view, which has none, pays for it once)
        draws = 1 if gravity is not None or self.frames else FLOOR_DRAWS
        for _ in range(draws):
            floor = (floor_from_gravity(low, gravity) if gravity is not None
                     else fit_floor_ransac(low, self.rng))
            if floor is None:
                continue
            # nothing stands under a floor: a plane with points below it is something else
            below = view.points[view.valid] @ floor[0] + floor[1] < -BELOW_FLOOR
            if below.mean() < BELOW_SHARE:
                self.floor = floor
                return

    # ------------------------------------------------------------------ people
    def foreground(self, view):
        """Pixels that may be a person: valid, above the floor, in front of the background."""
        fg = view.valid.copy()
        hgt = self.height(view.points)
        if hgt is not None:
            fg &= hgt > FLOOR_MARGIN
        if self.background is not None:
            bg = self.background
            fg &= ~((bg > 0) & (view.z > bg - (0.1 + 0.01 * view.z ** 2)))
        return fg

    def people(self, view, gravity=None):
        """Blobs of person shape, nearest first (their parts are found when asked: find_parts)."""
        if self.frames % (FLOOR_RETRY if self.floor is None else FLOOR_EVERY) == 0:
            self._update_floor(view, gravity)
        self.frames += 1
        fg = self.foreground(view)
        focal = view.camera.fx
        labels, count = label_components(fg, view.points, max_link(view.z, focal))
        groups = self._groups(view, labels, count)
        up, lat = body_axes(self.up())
        blobs = []
        before, self._no_person = self._no_person, []
        for k, mask in enumerate(groups):
            # A wall or a sofa is analysed again only when it changes, or after NO_PERSON_KEPT frames
            sig = _signature(view, mask)
            last = next((at for old, at in before if _same_group(sig, old)), None)
            if last is not None and self.frames - last < NO_PERSON_KEPT:
                self._no_person.append((sig, last))
                continue
            found = [b for b in self._split(view, mask) if self._person_like(b, up, lat)]
            for b in found:
                b.group = k
            blobs += found
            if not found:
                self._no_person.append((sig, self.frames))
        blobs.sort(key=lambda b: b.centre[2])
        return blobs

    def _groups(self, view, labels, count):
        """Masks of components big enough for a person, each with the fragments beside it."""
        if count == 0:
            return []
        lab = labels.ravel()
        on = lab >= 0
        z = view.z.ravel()[on]
        area = np.bincount(lab[on], weights=(z / view.camera.fx) ** 2, minlength=count)
        # a component of a limb's size without a torso's core (a forearm raised in front of
        # the body, cut off by its depth jump) is a fragment too: on its own it is no person,
        # and its points were lost
        limb = (area >= MIN_BLOB) & (area < LIMB_AREA)
        limb[limb] = [not _has_core(view, labels, c) for c in np.flatnonzero(limb)]
        big = np.flatnonzero((area >= MIN_BLOB) & ~limb)
        if not len(big):
            return []
        members = {int(b): [int(b)] for b in big}
        owner = self._join_occluded(view, lab, on, big, members)
        small = np.flatnonzero((area < MIN_BLOB) & (area >= FRAGMENT_MIN) | limb)
        if len(small):
            pts = view.points.reshape(-1, 3)[on]
            lab_on = lab[on]
            order = np.argsort(lab_on, kind="stable")
            bounds = np.searchsorted(lab_on[order], np.arange(count + 1))
            sorted_pts = pts[order]
            # only fragments whose centre lies within reach of a big blob's bounding box
            lo = np.minimum.reduceat(sorted_pts, bounds[:-1])
            hi = np.maximum.reduceat(sorted_pts, bounds[:-1])
            cen = 0.5 * (lo[small] + hi[small])
            reach = FRAGMENT_GAP + 0.15
            near = ((cen[:, None] > lo[big][None] - reach) & (cen[:, None] < hi[big][None] + reach)).all(-1)
            of = lambda c: sorted_pts[bounds[c]:bounds[c + 1]].astype(np.float64)      # noqa: E731
            big_pts = {}
            some = near.any(1)
            for s, close in zip(small[some], near[some]):
                sp = of(s)
                sp = sp[::max(1, len(sp) // FRAGMENT_SAMPLES)]
                best, gap = None, FRAGMENT_GAP
                for b in big[close & (box_gap(lo[s], hi[s], lo[big], hi[big]) < FRAGMENT_GAP)]:
                    bp = big_pts.get(b)
                    if bp is None:
                        bp = of(b)
                        bp = bp[::max(1, len(bp) // FRAGMENT_BLOB_SAMPLES)]
                        bp = big_pts[b] = (bp, np.einsum("ij,ij->i", bp, bp))
                    d2 = np.einsum("ij,ij->i", sp, sp)[:, None] + bp[1][None] - 2.0 * (sp @ bp[0].T)
                    dmin = float(np.sqrt(max(d2.min(), 0.0)))
                    if dmin < gap:
                        best, gap = int(b), dmin
                if best is not None:
                    members[owner[best]].append(int(s))
        out = []
        for m in members.values():
            if m:
                chosen = np.zeros(count + 1, bool)      # the last entry for -1 (no component)
                chosen[m] = True
                out.append(chosen[labels])
        return out

    def _join_occluded(self, view, lab, on, big, members):
        """Join big components one above the other at the same place and depth: one person cut
        in two by something in front (another's arm across the body)."""
        owner = {int(b): int(b) for b in big}
        if len(big) < 2:
            return owner
        pts = view.points.reshape(-1, 3)[on]
        lab_on = lab[on]
        up = self.up()
        box = {}
        for b in big:
            p = pts[lab_on == b]
            h = p @ up
            x5, x95 = np.percentile(p[:, 0], (5, 95))
            box[int(b)] = (x5, x95, h.min(), h.max(), median(p[:, 2]), median(h))
        order = sorted(box, key=lambda b: box[b][5])          # lowest first
        for i, lower in enumerate(order):
            for upper in order[i + 1:]:
                lo, hi = box[lower], box[upper]
                overlap = min(lo[1], hi[1]) - max(lo[0], hi[0])
                narrow = min(lo[1] - lo[0], hi[1] - hi[0])
                gap = hi[2] - lo[3]             # negative: the parts overlap in height
                if (overlap > 0.5 * narrow and gap < OCCLUDED_GAP and hi[5] - lo[5] > OCCLUDED_RISE
                        and abs(lo[4] - hi[4]) < OCCLUDED_DEPTH):
                    a, b = owner[lower], owner[upper]
                    if a != b:
                        members[b].extend(members[a])
                        members[a] = []
                        for k, v in owner.items():
                            if v == a:
                                owner[k] = b
        return owner

    def _graph(self, view, mask):
        step = 1
        while mask[::step, ::step].sum() > GRAPH_NODES:
            step += 1
        sub = mask[::step, ::step]
        pts = view.points[::step, ::step]
        z = view.z[::step, ::step]
        focal = view.camera.fx / step
        g = SurfaceGraph(pts, sub, max_link(z, focal), bridge=FRAGMENT_GAP)
        h, w = sub.shape
        border = (g.ys == 0) | (g.ys == h - 1) | (g.xs == 0) | (g.xs == w - 1)
        g.inner = self._inner(view, mask, g, step, CORE_DEPTH)
        return g, border, step

    @staticmethod
    def _inner(view, mask, g, step, depth):
        """The graph's nodes at least `depth` m inside the blob (its torso's core)."""
        if not g.n:
            return np.zeros(0, bool)
        return _inner_at(mask[::step, ::step], view.points[::step, ::step], view.z[::step, ::step],
                         view.camera.fx / step, g.ys, g.xs, depth)

    def _split(self, view, mask):
        """The blob of each torso in a group (touching people are split at the geodesic middle)."""
        g, border, step = self._graph(view, mask)
        if g.n < 8:
            return []
        z = g.points[:, 2]
        node_area = (z * step / view.camera.fx) ** 2
        for depth in (CORE_DEPTH, NARROW_CORE):
            # a torso seen edge-on (a person turned side-on) or half hidden is too narrow for
            # the usual core: a shallower one is looked for
            if depth != CORE_DEPTH:
                g.inner = self._inner(view, mask, g, step, depth)
            lab, count = g.components(g.inner)
            area = np.bincount(lab[lab >= 0], weights=node_area[lab >= 0], minlength=count)
            torsos = np.flatnonzero(area >= TORSO_AREA)
            if len(torsos):
                break
        else:
            return []
        torsos = self._torsos(g, lab, torsos, area)
        cores = [np.flatnonzero(np.isin(lab, t)) for t in torsos]
        if len(cores) == 1:
            return [self._blob(view, mask, g, border, step, cores[0])]
        dist, pred = g.dijkstra(np.concatenate(cores))
        owner = np.full(g.n, -1)
        for k, c in enumerate(cores):
            owner[c] = k
        owner = owner[roots(pred)]
        out = []
        for k, c in enumerate(cores):
            nodes = owner == k
            if nodes.sum() < 8:
                continue
            sub = np.zeros(mask[::step, ::step].shape, bool)
            sub[g.ys[nodes], g.xs[nodes]] = True
            m = np.zeros_like(mask)
            m[::step, ::step] = sub
            if step > 1:
                m = _spread(m, step) & mask
            g2, index = g.subgraph(nodes)
            blob = self._blob(view, m, g2, border[nodes], step, index[c])
            # a node's shortest path to the nearest core runs through nodes of that core's
            # owner only: on the blob's own graph the distances from its core are the same
            p = pred[nodes]
            blob.geodesic = (dist[nodes], np.where(p >= 0, index[np.maximum(p, 0)], -1))
            out.append(blob)
        return out

    def _torsos(self, g, lab, torsos, area):
        """The cores of each person's torso (lists of core labels): a share of the largest,
        beside every other person's torso rather than below it. A core under another joins it
        (a thigh's core; a person's hips cut from their chest by an arm held across, which with
        three people touching may lie beside the largest core, a neighbour's)."""
        up = self.up()
        big = torsos[np.argmax(area[torsos])]
        centres = {t: g.points[lab == t].mean(0) for t in torsos}
        keep = [[big]]
        for t in torsos:
            if t == big or area[t] < TORSO_SHARE * area[big]:
                continue
            off = centres[t] - np.array([centres[k[0]] for k in keep])
            rise = np.abs(off @ up)
            beside = np.linalg.norm(off - np.outer(off @ up, up), axis=1)
            apart = (beside > TORSO_APART) & (rise < beside)
            if apart.all():
                keep.append([t])
            else:
                keep[int(np.argmin(np.where(apart, np.inf, np.hypot(rise, beside))))].append(t)
        return keep

    @staticmethod
    def _blob(view, mask, g, border, step, core):
        return Blob(mask, g, border, step, core, g.points[core].mean(0))

    def _person_like(self, blob, up, lat):
        """A person has a human height, is not flat (a wall, a door) and has a torso of human
        width (a new one also a head: see find_parts)."""
        g = blob.graph
        pts = g.points
        h = pts @ up
        low, high = percentiles(h, (1, 99))
        extent = float(high - low)
        if not PERSON_HEIGHT[0] <= extent <= PERSON_HEIGHT[1]:
            return False
        centred = pts - pts.mean(0)
        _, s, vt = np.linalg.svd(centred[::max(1, len(pts) // 500)], full_matrices=False)
        tol = PLANE_TOL + PLANE_TOL_Z2 * median(pts[:, 2]) ** 2   # depth noise grows as z^2
        if np.mean(np.abs(centred @ vt[2]) < tol) >= PLANAR:
            return False
        core_lat = pts[blob.core] @ lat
        low, high = percentiles(core_lat, (2, 98))
        if high - low > TORSO_WIDTH:
            return False
        return True

    def find_parts(self, blob):
        """The blob's limbs (detect.Parts), found once: whether it shows a head, and its stature
        when it stands on the floor in view whole."""
        if blob.parts is not None:
            return blob.parts
        g = blob.graph
        up, lat = body_axes(self.up())
        parts = blob.parts = label_limbs(find_parts(g, blob.border, blob.core, blob.geodesic),
                                         g.points, up, lat)
        head = next((limb for limb in parts.limbs if limb.kind == "head"), None)
        if head is not None:
            hgt = self.height(np.array([head.curve[-1]] + [l.curve[-1] for l in parts.limbs
                                                             if l.kind == "leg"]))
            if hgt is not None and len(hgt) > 1 and hgt[1:].min() < STANDS and not head.cut:
                parts.stature = float(hgt[0]) + HEAD_CROWN
        # a new person shows a head, or a torso reaching the top of the picture (a person
        # already followed may hide the head behind a raised arm)
        blob.headed = head is not None or bool((g.ys[blob.core] == 0).any())
        return parts

    def learn(self, view, keep, stable_frames=60):
        """Pixels whose depth stayed put for `stable_frames` frames away from every person (the
        `keep` mask: users and blobs with a head) become background (the farthest such depth
        is kept)."""
        if not self.learn_background:
            return
        z = view.z
        m = _spread(keep, 5)
        if self.background is None or self.background.shape != z.shape:
            self.background = np.zeros_like(z)
            self._ref = z.copy()
            self._count = np.zeros(z.shape, np.int32)
        stable = (z > 0) & (np.abs(z - self._ref) < 0.03 + 0.01 * z * z)
        self._count = np.where(stable, self._count + 1, 0)
        self._ref = np.where(stable, self._ref, z)
        learn = (self._count >= stable_frames) & ~m
        upd = learn & (z > self.background)
        self.background[upd] = z[upd]


def _has_core(view, labels, c):
    """Whether component c of labels holds a torso's core (CORE_DEPTH from its edges and depth
    jumps, TORSO_AREA of it)."""
    mask = labels == c
    ys, xs = np.nonzero(mask)
    focal = view.camera.fx
    core = _inner_at(mask, view.points, view.z, focal, ys, xs, CORE_DEPTH)
    return float(((view.z[ys[core], xs[core]] / focal) ** 2).sum()) >= TORSO_AREA


def _inner_at(mask, points, z, focal, ys, xs, depth):
    """graph.inner of mask at its pixels (ys, xs), eroded within their box and a pixel around
    it (the same result as over the whole picture, whose border is no edge either)."""
    y0, x0 = max(int(ys.min()) - 1, 0), max(int(xs.min()) - 1, 0)
    box = (slice(y0, int(ys.max()) + 2), slice(x0, int(xs.max()) + 2))
    return inner(mask[box], points[box], max_link(z[box], focal), focal, depth)[ys - y0, xs - x0]


def _signature(view, mask):
    """A group's pixel count, pixel box and median depth."""
    ys, xs = np.nonzero(mask)
    return len(ys), ys.min(), ys.max(), xs.min(), xs.max(), median(view.z[ys, xs])


def _same_group(a, b):
    share, pixels, depth = SAME_GROUP
    return (abs(a[0] - b[0]) <= share * b[0] and max(abs(a[k] - b[k]) for k in (1, 2, 3, 4)) <= pixels
            and abs(a[5] - b[5]) <= depth)


def box_gap(lo_a, hi_a, lo_b, hi_b):
    """The distance between axis-aligned boxes (0 where they meet): no point pair of the two is
    nearer. Boxes broadcast: (3,) against (B, 3) gives (B,)."""
    return np.linalg.norm(np.maximum(0.0, np.maximum(lo_a - hi_b, lo_b - hi_a)), axis=-1)


def _spread(mask, r):
    """The mask dilated by r pixels (square)."""
    m = mask.copy()
    for _ in range(r):
        m[1:] |= m[:-1].copy()
        m[:-1] |= m[1:].copy()
        m[:, 1:] |= m[:, :-1].copy()
        m[:, :-1] |= m[:, 1:].copy()
    return m
