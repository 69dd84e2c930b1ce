"""Fit the 25-joint template inside a bare humanoid mesh, from its shape.

In the body's frame (frame.py) the five limb ends are the geodesic extremities seen from the
belly (limbs.py): the head is the highest near the symmetry plane, the feet the lowest, the
hands the two others, left and right by their side of the plane. Slices across each limb
(level sets of the distance from its end) give its axis (their centres) and its thickness
(their radii): a slice that suddenly grows has reached the trunk (armpit, crotch, shoulders);
the narrowest slices are the wrist and the neck; the elbow and knee lie halfway along the
limb, the ankle where the leg's axis rises off the foot. The spine lies on the symmetry plane
halfway through the trunk's depth. The arms' pose is whatever their slices show.
"""

import numpy as np

from ..core.errors import ZZError
from ..core.skeleton import JOINTS, TEMPLATE_PARENTS
from .frame import find_frame
from .inside import Surface
from .limbs import Slices, limb_ends
from .skin import find_skin

STEP = 0.01             # slices this share of the height apart
GROWTH = 1.25           # a slice this much wider than 4 slices before has reached the trunk
BELLY = 0.55            # height share where the geodesic distances start
FOOT_REACH = 0.2        # feet end below this share of the height
HAND_SIDE = 0.03        # a hand's end lies at least this far off the symmetry plane (share of height)
HEAD_SIDE = 0.1         # the head's end lies this close to the symmetry plane (share of height)
OFF_PLANE = 1e-4        # rays along the symmetry plane are cast this share of the height beside it
ACROSS = 0.03           # share of a slice's area across the symmetry plane: the leg has met the other
LIMB = 0.8              # a limb end reaching this share of the five's median counts as a limb
HEAD_TOP = 0.85         # the head's end is above this share of the height
ANKLE = 0.048           # ankle height (share of the body's height)
ROOT_ABOVE_HIPS = 0.118 # the template's root lies this share of the height from its hips along the spine
NARROWING = 0.9         # a head's slices have narrowed to this share of its widest once past it
RAISED = 1.5           # an ankle bend above this many ankle heights is a raised ankle
BEND = 20.0             # degrees: a limb's axis turning by this much at a joint shows the joint
OPENNI_JOINTS = ("HEAD", "TORSO", "ROOT", "SHOULDER_LEFT", "ELBOW_LEFT", "HAND_LEFT",
                 "SHOULDER_RIGHT", "ELBOW_RIGHT", "HAND_RIGHT", "HIP_LEFT", "KNEE_LEFT",
                 "ANKLE_LEFT", "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT")


class Fit:
    """Fitted joints (25, 3) in the file's coordinates, in JOINTS order, with what was found."""

    def __init__(self, joints, frame, skin, ends, notes):
        self.joints = joints
        self.frame = frame
        self.skin = skin
        self.ends = ends            # {'HEAD': node, 'HAND_LEFT': node, ...}
        self.notes = notes

    def position(self, name):
        return self.joints[JOINTS.index(name)]

    def body_joints(self):
        """The joints in the template frame, in metres (feet on the floor, facing -Z, left at -X)."""
        return self.frame.to_body(self.joints) * self.frame.unit


def fit_mesh(mesh, up="auto", facing="auto", progress=None, frame=None, hints=None):
    """Find the skin, the frame (unless given) and the 25 joints of a humanoid mesh; ZZError when it is
    not one. hints: {joint: position in the file's space} the user placed, kept as they are (a hand,
    foot or head hint also picks the limb end nearest it)."""
    say = progress or (lambda text: None)
    say("finding the skin")
    skin = find_skin(mesh)
    graph = skin.graph
    if frame is None:
        say(f"finding the frame ({graph.n} surface nodes)")
        frame = find_frame(graph.points, graph.area, up, facing)
    say("finding the limbs")
    points = frame.to_body(graph.points)
    body_hints = {k: frame.to_body(v) for k, v in (hints or {}).items()}
    joints, ends, notes = fit_joints(graph, points, frame.height, Surface(points[skin.triangles]), body_hints)
    return Fit(frame.to_file(joints), frame, skin, ends, frame.found + notes)


def fit_joints(graph, points, height, surface=None, hints=None):
    """The 25 joints (body frame) from the surface graph with node `points` in the body frame and
    the skin's surface there (inside.Surface); hints: {joint: body-frame position} kept as given."""
    h = height
    hints = hints or {}
    start = int(np.argmin(((points - np.array([0.0, BELLY * h, 0.0])) ** 2).sum(1)))
    _, found = limb_ends(graph, points, h, start)
    ends = _name_ends(found, points, h, hints)
    step = STEP * h
    j = {}
    notes = []
    for side, sign in (("LEFT", -1.0), ("RIGHT", 1.0)):
        node, _, field = ends["HAND_" + side]
        _arm(j, side, points, graph.area, field, node, h, step, notes)
        node, _, field = ends["FOOT_" + side]
        _leg(j, side, points, graph.area, field, node, h, step, notes, surface)
    node, _, field = ends["HEAD"]
    _head(j, points, graph.area, field, h, step, surface)
    j.update({k: np.asarray(v, float) for k, v in hints.items()})
    _spine(j, points, h, surface)
    j.update({k: np.asarray(v, float) for k, v in hints.items()})
    if surface is not None:
        for name in JOINTS:
            parent = TEMPLATE_PARENTS[name]
            if parent is not None and name not in hints:
                j[name] = surface.pulled_inside(j[name], j[parent])
    joints = np.array([j[name] for name in JOINTS])
    arm = np.degrees(np.arctan2(-(j["ELBOW_LEFT"][1] - j["SHOULDER_LEFT"][1]),
                                abs(j["ELBOW_LEFT"][0] - j["SHOULDER_LEFT"][0])))
    notes.append(f"arms {arm:.0f} degrees below horizontal ({'T' if arm < 20 else 'A' if arm < 60 else 'down'}-pose)")
    if hints:
        notes.append(f"kept where placed: {', '.join(sorted(hints))}")
    return joints, {k: v[0] for k, v in ends.items()}, notes


def _name_ends(found, points, h, hints):
    """Head, hands and feet among the limb ends (the ends nearest the hints for them, if any); ZZError
    when they are not a humanoid's."""
    near = {}
    for name in ("HEAD", "HAND_LEFT", "HAND_RIGHT", "FOOT_LEFT", "FOOT_RIGHT"):
        if name in hints and found:
            near[name] = min(found, key=lambda e: float(np.linalg.norm(points[e[0]] - hints[name])))
    if len(set(id(e) for e in near.values())) == 5:
        return near
    if len(found) < 5:
        raise ZZError(f"not a humanoid: {len(found)} limb end{'s' if len(found) != 1 else ''} found "
                      "(a head, two hands and two feet are needed)")
    pos = {v: points[v] for v, _, _ in found}
    low = [e for e in found if pos[e[0]][1] < FOOT_REACH * h]
    feet = {}
    for side, sign in (("LEFT", -1.0), ("RIGHT", 1.0)):
        mine = [e for e in low if pos[e[0]][0] * sign > 0]
        if not mine:
            raise ZZError(f"not a humanoid standing upright: no {side.lower()} foot at the bottom of the mesh")
        feet["FOOT_" + side] = min(mine, key=lambda e: pos[e[0]][1])
    if len(low) > 3:
        raise ZZError(f"not a humanoid: {len(low)} limbs reach the floor (two feet expected)")
    rest = [e for e in found if e not in feet.values()]
    middle = [e for e in rest if abs(pos[e[0]][0]) < HEAD_SIDE * h]
    named = dict(feet)
    for side, sign in (("LEFT", -1.0), ("RIGHT", 1.0)):
        mine = [e for e in rest if pos[e[0]][0] * sign > HAND_SIDE * h and pos[e[0]][1] >= FOOT_REACH * h]
        off = [e for e in mine if e not in middle]
        if not mine:
            raise ZZError(f"not a humanoid: no {side.lower()} hand found")
        named["HAND_" + side] = max(off or mine, key=lambda e: e[1])
    hands = (named["HAND_LEFT"][0], named["HAND_RIGHT"][0])
    middle = [e for e in middle if e[0] not in hands]
    if not middle:
        raise ZZError("not a humanoid: no head found on the symmetry plane")
    # an end on the symmetry plane is the head (or a chin) or a tail: the head's end lies near the hands
    # and far from the feet, a tail leaves from the hips; of the head-like ends the highest
    feet_nodes = (feet["FOOT_LEFT"][0], feet["FOOT_RIGHT"][0])
    lead = {id(e): float(sum(e[2][f] for f in feet_nodes) - sum(e[2][k] for k in hands)) for e in middle}
    best = max(lead.values())
    if best <= 0:
        raise ZZError("not a humanoid: no head found (the ends on the symmetry plane are nearer the feet "
                      "than the hands)")
    head = max((e for e in middle if lead[id(e)] > 0.5 * best), key=lambda e: pos[e[0]][1])
    named["HEAD"] = head
    typical = np.median([e[1] for e in named.values()])
    tails = [e for e in middle if e is not head and e[1] > LIMB * typical]
    limbs = [e for e in found if e[1] > LIMB * typical and e not in tails[:1]]
    if len(limbs) > 5:
        raise ZZError(f"not a humanoid: {len(limbs)} limbs of about the same reach (five expected: "
                      "a head, two arms, two legs, and a tail on the symmetry plane)")
    if pos[head[0]][1] < HEAD_TOP * h:
        raise ZZError("not a humanoid standing upright: the head is not at the top")
    return named


def _reach(sl, first, h):
    """The last slice before the limb joins the trunk: the first slice (and the one 2 on) wider by
    GROWTH than any slice from `first` to 4 before it (a limb only thickens slowly towards the trunk)."""
    r = np.where(sl.empty, np.nan, sl.radius)
    for k in range(first + 4, len(r) - 2):
        if np.isnan(r[k]):
            return k - 1
        base = np.nanmax(r[first:k - 3])
        if r[k] > GROWTH * base and r[k + 2] > GROWTH * base:
            return k - 1
    return len(r) - 1


def _at(sl, distance):
    """The slice centre at a distance from the limb end (interpolated)."""
    x = distance / sl.step - 0.5
    k = int(np.clip(np.floor(x), 0, len(sl.centre) - 2))
    f = float(np.clip(x - k, 0.0, 1.0))
    a, b = sl.centre[k], sl.centre[k + 1]
    if sl.empty[k]:
        return b
    if sl.empty[k + 1]:
        return a
    return a + f * (b - a)


def _arm(j, side, points, area, field, tip, h, step, notes):
    sl = Slices(points, area, field, step, 0.8 * h)
    last = _reach(sl, int(0.2 * h / step), h)
    length = sl.distance[last]
    # the wrist: the narrowest slice past the hand's widest (the palm; the fingers before it are thin)
    hi = max(int(0.45 * last), 3)
    radius = np.where(sl.empty, np.nan, sl.radius)
    palm = int(np.nanargmax(radius[:max(int(0.35 * last), 2)]))
    wrist = palm + int(np.nanargmin(radius[palm:max(hi, palm + 2)]))
    end = sl.centre[last]
    direction = end - sl.centre[(last + wrist) // 2]
    direction /= np.linalg.norm(direction) + 1e-300
    r = sl.radius[last]
    down = max(0.0, -direction[1])       # the arm points down from the shoulder by this sine
    shoulder = end + direction * 0.5 * r + np.array([0.0, 0.5 * r * down, 0.0])
    wrist_d = sl.distance[wrist]
    j["SHOULDER_" + side] = shoulder
    j["ELBOW_" + side] = _at(sl, 0.5 * (wrist_d + length))
    j["WRIST_" + side] = sl.centre[wrist]
    j["HAND_" + side] = _at(sl, 0.85 * wrist_d)
    j["INDEX_" + side] = _at(sl, 0.5 * step)
    j["THUMB_" + side] = _thumb(points, field, wrist_d, sl.centre[wrist], points[tip], side)


def _thumb(points, field, wrist_d, wrist, tip, side):
    """The hand's point farthest from its axis on the front and inner side, in its outer half."""
    hand = np.flatnonzero((field < 0.6 * wrist_d) & (field > 0.15 * wrist_d))
    if len(hand) == 0:
        return 0.5 * (wrist + tip)
    axis = (tip - wrist) / (np.linalg.norm(tip - wrist) + 1e-300)
    off = points[hand] - wrist
    perp = off - np.outer(off @ axis, axis)
    inward = np.array([1.0 if side == "LEFT" else -1.0, 0.0, -1.0]) / np.sqrt(2.0)
    best = points[hand[int(np.argmax(perp @ inward))]]
    # the centre of the thumb's tip, inside it (the point found is on its skin)
    cap = hand[np.linalg.norm(points[hand] - best, axis=1) < 0.2 * np.linalg.norm(best - wrist)]
    return points[cap].mean(0) if len(cap) else best


def _leg(j, side, points, area, field, tip, h, step, notes, surface=None):
    sl = Slices(points, area, field, step, 0.9 * h, side=-1.0 if side == "LEFT" else 1.0)
    # the leg ends where its slices reach the other leg, across the symmetry plane
    first = int(0.3 * h / step)
    over = np.flatnonzero(sl.across[first:] > ACROSS)
    last = first + int(over[0]) - 1 if len(over) else len(sl.across) - 1
    top = sl.centre[last]
    r = sl.radius[last]
    ankle_d, knee_d, ankle, knee = _leg_bends(sl, last, h, step)
    hip = _hip(sl, knee_d, last, h, surface)
    j["HIP_" + side] = top + np.array([0.0, 0.8 * r, 0.0]) if hip is None else hip
    j["ANKLE_" + side] = _at(sl, ankle_d) if ankle is None else ankle
    j["KNEE_" + side] = _at(sl, knee_d) if knee is None else knee
    j["FOOT_" + side] = _at(sl, 1.5 * step)


def _hip(sl, knee_d, last, h, surface):
    """The hip on the thigh's axis (its slices' centres from the knee to the crotch) one thigh radius
    beyond the crotch, the trunk's lowest point between the legs on the symmetry plane, both taken
    along the thigh (as it would be stood on), or the thigh's axis at the crotch when no trunk lies
    beyond it; None when there is no surface or too few slices."""
    first = int(knee_d / sl.step)
    ok = np.flatnonzero(~sl.empty[first:last + 1]) + first
    if surface is None or len(ok) < 3:
        return None
    c = sl.centre[ok]
    mean = c.mean(0)
    axis = np.linalg.svd(c - mean)[2][0]
    axis = axis if axis @ (c[-1] - c[0]) > 0 else -axis
    up = np.array([0.0, axis[1], axis[2]])
    if np.linalg.norm(up) < 0.5:
        return None
    up /= np.linalg.norm(up)
    # (just off the plane: a symmetric mesh has edges on it, which a ray along it meets twice or not at all)
    above = np.array([OFF_PLANE * h, sl.centre[last, 1], sl.centre[last, 2]]) + 0.1 * h * up
    t = surface.hits(above, -up)
    t = t[t > 0]
    if len(t) % 2 == 0 or not 0.0 < t[0] < 0.3 * h:
        # no trunk above the crotch (legs joining the body's far end): the thigh's axis at the crotch
        return mean + ((sl.centre[last] - mean) @ axis) * axis
    crotch = above - t[0] * up
    crotch[0] = 0.0
    s = (float(np.median(sl.radius[ok])) - (mean - crotch) @ up) / (axis @ up)
    return mean + s * axis


def _off_the_foot(sl, last, h, step):
    """Distance from the foot's end where the leg's axis rises above the ankle height (interpolated)."""
    heights = np.where(sl.empty, -np.inf, sl.centre[:, 1])
    rising = np.flatnonzero(heights[:last] >= ANKLE * h)
    ankle_k = int(rising[0]) if len(rising) else last // 8
    ankle_d = sl.distance[ankle_k]
    if ankle_k > 0 and not sl.empty[ankle_k - 1]:
        y0, y1 = sl.centre[ankle_k - 1, 1], sl.centre[ankle_k, 1]
        f = np.clip((ANKLE * h - y0) / max(y1 - y0, 1e-12), 0.0, 1.0)
        ankle_d = sl.distance[ankle_k - 1] + f * step
    return ankle_d


def _leg_bends(sl, last, h, step):
    """Distances from the foot's end of the ankle and the knee: the leg's axis (its slices' centres up
    to the crotch) as three straight runs, foot, shin and thigh; a raised ankle (a creature's, walking
    on its toes) where the first turns into the second well above the floor, else where the axis rises
    off the foot; the knee where the shin turns into the thigh when it bends there by BEND degrees or
    more, else halfway from the ankle to the crotch."""
    ok = np.flatnonzero(~sl.empty[:last + 1])
    c = sl.centre[ok]
    n = len(c)
    if n < 12:
        ankle_d = _off_the_foot(sl, last, h, step)
        return ankle_d, 0.5 * (ankle_d + sl.distance[last]), None, None
    # squared distances from the best line through c[i:k], for all i < k, from running sums
    s1 = np.vstack([np.zeros(3), np.cumsum(c, 0)])
    s2 = np.concatenate([np.zeros((1, 3, 3)), np.cumsum(c[:, :, None] * c[:, None, :], 0)])
    least = 3
    i, k = np.triu_indices(n + 1, least)
    m = (k - i)[:, None]
    mean = (s1[k] - s1[i]) / m
    cov = (s2[k] - s2[i]) / m[:, :, None] - mean[:, :, None] * mean[:, None, :]
    vals = np.linalg.eigvalsh(cov)
    cost = np.full((n + 1, n + 1), np.inf)
    cost[i, k] = m[:, 0] * (vals[:, 0] + vals[:, 1])
    total = cost[0, :, None] + cost + cost[None, :, n]        # runs 0..a, a..b, b..n
    a, b = np.unravel_index(int(np.argmin(total)), total.shape)

    def line(x, y):
        """(direction, mean) of the best line through c[x:y]."""
        q = c[x:y]
        centre = q.mean(0)
        return np.linalg.eigh(np.cov((q - centre).T))[1][:, 2], centre

    def turn(d0, d1):
        return float(np.degrees(np.arccos(np.clip(abs(d0 @ d1), -1.0, 1.0))))

    foot, shin, thigh = line(0, a), line(a, b), line(b, n)
    ankle_d = 0.5 * (sl.distance[ok[a - 1]] + sl.distance[ok[a]])
    ankle = _corner(foot, shin, 0.5 * (c[a - 1] + c[a]), sl.radius[ok[a]])
    if turn(foot[0], shin[0]) < BEND or c[a, 1] < RAISED * ANKLE * h:
        ankle_d, ankle = _off_the_foot(sl, last, h, step), None
    if turn(shin[0], thigh[0]) >= BEND:
        knee_d = 0.5 * (sl.distance[ok[b - 1]] + sl.distance[ok[b]])
        knee = _corner(shin, thigh, 0.5 * (c[b - 1] + c[b]), sl.radius[ok[b]])
    else:
        knee_d, knee = 0.5 * (ankle_d + sl.distance[last]), None
    return ankle_d, knee_d, ankle, knee


def _corner(run0, run1, at, radius):
    """Where two straight runs of a bent limb's axis meet (the closest points of their lines), when
    that lies within a limb radius of `at` (the slices' centres there cut the bend's inside corner)."""
    d0, m0 = run0
    d1, m1 = run1
    w = m0 - m1
    b = d0 @ d1
    denom = 1.0 - b * b
    if denom < 1e-9:
        return None
    t0 = (b * (d1 @ w) - (d0 @ w)) / denom
    t1 = ((d1 @ w) - b * (d0 @ w)) / denom
    p = 0.5 * (m0 + t0 * d0 + m1 + t1 * d1)
    return p if np.linalg.norm(p - at) < radius else None


def _head(j, points, area, field, h, step, surface):
    """Neck at the narrowest slice below the head's widest, head halfway from there to the crown."""
    sl = Slices(points, area, field, step, 0.4 * h)
    radius = np.where(sl.empty, np.nan, sl.radius)
    first = int(0.12 * h / step)
    widest = int(np.nanargmax(radius[:first]))
    low = np.inf
    neck = widest
    for k in range(widest, len(radius)):
        if np.isnan(radius[k]):
            continue
        if radius[k] >= radius[widest] and low > NARROWING * radius[widest]:
            widest, low, neck = k, np.inf, k      # still widening: a long head (a snout) before the neck
            continue
        if radius[k] > 1.5 * low:
            break
        if radius[k] < low:
            low, neck = radius[k], k
    # the slices across a neck slant (the chin is further from the crown than the nape): the neck goes
    # halfway through the body across the neck's axis, the head halfway through at its middle height
    axis = sl.centre[min(neck + 3, len(radius) - 1)] - sl.centre[max(neck - 3, 0)]
    j["NECK"] = _mid_across(points, sl.centre[neck], axis, h, surface)
    head_y = 0.5 * (sl.centre[0, 1] + j["NECK"][1])
    j["HEAD"] = np.array([0.0, head_y, _mid_depth(points, head_y, h, surface)])


def _spine(j, points, h, surface):
    """Waist, root and torso on the symmetry plane along the line from the hips to the neck, each
    halfway through the body across that line (a level trunk as well as an upright one): the waist
    level with the hips, the torso with the shoulders, the root as far from the hips as the template's
    (a share of the height, not of the trunk: the pelvis does not lengthen with a long trunk)."""
    hips = 0.5 * (j["HIP_LEFT"] + j["HIP_RIGHT"])
    shoulders = 0.5 * (j["SHOULDER_LEFT"] + j["SHOULDER_RIGHT"])
    base = np.array([0.0, hips[1], hips[2]])
    axis = np.array([0.0, j["NECK"][1] - hips[1], j["NECK"][2] - hips[2]])
    axis /= np.linalg.norm(axis) + 1e-300
    waist = -0.015 * h
    torso = (shoulders - base) @ axis - 0.01 * h
    root = min(ROOT_ABOVE_HIPS * h, waist + 0.7 * (torso - waist))
    for name, s in (("WAIST", waist), ("TORSO", torso), ("ROOT", root)):
        j[name] = _mid_across(points, base + s * axis, axis, h, surface)


def _mid_across(points, at, axis, h, surface=None):
    """On the symmetry plane, halfway through the body along the line through `at` across `axis`
    (the inside stretch holding `at`, else the longest)."""
    at = np.array([0.0, at[1], at[2]])
    axis = np.array([0.0, axis[1], axis[2]])
    if np.linalg.norm(axis) < 1e-12:
        axis = np.array([0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    if abs(axis[1]) > np.cos(np.radians(0.5)):
        return np.array([0.0, at[1], _mid_depth(points, at[1], h, surface)])
    across = np.array([0.0, -axis[2], axis[1]])
    if surface is not None:
        mid = surface.inside_stretch(at + [OFF_PLANE * h, 0.0, 0.0], across)
        if mid is not None:
            return mid * [0.0, 1.0, 1.0]
    return at


def _mid_depth(points, y, h, surface=None):
    """Halfway through the body's depth on the symmetry plane at height y: along the longest stretch
    inside the mesh of the line there from front to back (when the triangles are given)."""
    if surface is not None:
        mid = surface.longest_inside(np.array([0.0, y, 0.0]), np.array([0.0, 0.0, 1.0]))
        if mid is not None:
            return float(mid[2])
    near = (np.abs(points[:, 1] - y) < 0.015 * h) & (np.abs(points[:, 0]) < 0.04 * h)
    if not near.any():
        return 0.0
    z = points[near, 2]
    return 0.5 * (float(z.min()) + float(z.max()))
