"""Template roles of a rig's bones from its structure alone: hierarchy, chain lengths, symmetry, directions.

Legs and arms are the two mirrored pairs of sibling subtrees reaching furthest; the arms'
branch is the one below the other (the legs' branch is nearer the root) or, failing that,
the one the head chain also leaves. Along a leg the ankle is where the chain turns forward
and the knee the joint nearest the middle of hip to ankle; along an arm the shoulder and
elbow are the two joints before the wrist whose upper arm and forearm come closest to the
usual ratio (1.12). The character's left is up x forward, forward the way the feet point.
"""

import numpy as np

UPPER_TO_FOREARM = 1.12
FOOT_TURN_DEG = 35.0


class Structure:
    """A rig's tree with each bone's end (its children's mean head, else its tail)."""

    def __init__(self, rig):
        self.rig = rig
        n = len(rig)
        self.kids = [[] for _ in range(n)]
        for i, p in enumerate(rig.parents):
            if p >= 0:
                self.kids[p].append(i)
        self.ends = np.array([rig.heads[self.kids[i]].mean(0) if self.kids[i] else rig.tails[i]
                              for i in range(n)]).reshape(-1, 3)
        self.sub = [self._subtree(i) for i in range(n)]
        pts = np.vstack([rig.heads, rig.tails])
        self.size = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0

    def _subtree(self, i):
        out, stack = [], [i]
        while stack:
            k = stack.pop()
            out.append(k)
            stack.extend(self.kids[k])
        return out

    def reach(self, i, origin):
        """Furthest head or tail of the subtree from a point."""
        k = self.sub[i]
        return float(max(np.linalg.norm(self.rig.heads[k] - origin, axis=1).max(),
                         np.linalg.norm(self.rig.tails[k] - origin, axis=1).max()))

    def ancestors(self, i):
        out = []
        while i >= 0:
            out.append(i)
            i = self.rig.parents[i]
        return out

    def chain(self, i):
        """From bone i down through the child whose subtree reaches furthest, to a leaf."""
        out = [i]
        while self.kids[i]:
            head = self.rig.heads[i]
            i = max(self.kids[i], key=lambda k: (self.reach(k, head), len(self.sub[k])))
            out.append(i)
        return out

    def pairs(self):
        """Mirrored sibling subtrees (a, b, reach), furthest reaching first."""
        found = []
        for p in range(len(self.rig)):
            kids = self.kids[p]
            for x in range(len(kids)):
                for y in range(x + 1, len(kids)):
                    a, b = kids[x], kids[y]
                    na, nb = len(self.sub[a]), len(self.sub[b])
                    if abs(na - nb) > max(1, 0.1 * max(na, nb)):
                        continue
                    ra, rb = self.reach(a, self.rig.heads[a]), self.reach(b, self.rig.heads[b])
                    if min(ra, rb) < 0.85 * max(ra, rb) or max(ra, rb) < 0.05 * self.size:
                        continue
                    ca = self.rig.heads[self.sub[a]].mean(0)
                    cb = self.rig.heads[self.sub[b]].mean(0)
                    if np.linalg.norm(ca - cb) < 0.1 * max(ra, rb):
                        continue
                    found.append((a, b, 0.5 * (ra + rb)))
        return sorted(found, key=lambda t: -t[2])


def _points(st, chain):
    """Joint points along a chain: each bone's head, then the last bone's end."""
    return np.vstack([st.rig.heads[chain], st.ends[chain[-1]][None]])


def _path(points):
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _wrist(st, chain):
    """Index in the chain of the hand: the first bone with two or more children, else the last but one."""
    for k, b in enumerate(chain):
        if k >= 2 and len(st.kids[b]) >= 2:
            return k
    return max(2, len(chain) - 2) if len(chain) > 3 else len(chain) - 1


def arm_roles(st, chain):
    """(shoulder, elbow, wrist) bones of an arm chain, or None."""
    w = _wrist(st, chain)
    if w < 2:
        return None
    pts = _points(st, chain)
    s = _path(pts)
    best = None
    for e in range(1, w):
        fore = s[w] - s[e]
        if fore <= 0:
            continue
        for a in range(0, e):
            upper = s[e] - s[a]
            if upper <= 0:
                continue
            cost = abs(np.log(upper / (UPPER_TO_FOREARM * fore))) + 0.5 * (1.0 - (upper + fore) / max(s[w], 1e-9))
            if best is None or cost < best[0]:
                best = (cost, a, e)
    if best is None:
        return None
    return chain[best[1]], chain[best[2]], chain[w]


def leg_roles(st, chain, up):
    """(hip, knee, ankle, toe or None) bones of a leg chain, or None."""
    pts = _points(st, chain)
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    down = [(k, -np.dot(seg[k], up) / lengths[k]) for k in range(len(seg)) if lengths[k] > 1e-6]
    start = next((k for k, d in down if d > 0.8), None)
    if start is None:
        return None
    axis = None
    ankle = None
    for k in range(start + 1, len(seg)):
        if lengths[k] < 1e-6:
            continue
        leg = pts[k] - pts[start]
        if np.linalg.norm(leg) < 1e-6:
            continue
        axis = leg / np.linalg.norm(leg)
        cos = np.dot(seg[k], axis) / lengths[k]
        if np.degrees(np.arccos(np.clip(cos, -1, 1))) > FOOT_TURN_DEG and k >= start + 2:
            ankle = k
            break
    if ankle is None:
        ankle = len(chain) - 1 if len(chain) - 1 >= start + 2 else None
    if ankle is None or ankle <= start + 1:
        return None
    s = _path(pts)
    mid = 0.5 * (s[start] + s[ankle])
    knee = min(range(start + 1, ankle), key=lambda k: abs(s[k] - mid))
    toe = chain[ankle + 1] if ankle + 1 < len(chain) else None
    return chain[start], chain[knee], chain[ankle], toe


def structure_roles(rig):
    """{role: (bone index, confidence)} found from the structure alone (may be empty)."""
    st = Structure(rig)
    pairs = st.pairs()
    if len(pairs) < 2:
        return {}
    # The two furthest-reaching pairs at different branches are the legs and the arms.
    first = pairs[0]
    second = next((q for q in pairs[1:] if rig.parents[q[0]] != rig.parents[first[0]]
                   and not set(q[:2]) & set(st.sub[first[0]] + st.sub[first[1]])), None)
    if second is None:
        return {}
    pa, pb = rig.parents[first[0]], rig.parents[second[0]]
    if pb in st.ancestors(pa):
        legs, arms = second, first
    elif pa in st.ancestors(pb):
        legs, arms = first, second
    else:
        return {}
    waist, chest = rig.parents[legs[0]], rig.parents[arms[0]]
    up = rig.heads[arms[0]] + rig.heads[arms[1]] - rig.heads[legs[0]] - rig.heads[legs[1]]
    if np.linalg.norm(up) < 1e-9:
        return {}
    up = up / np.linalg.norm(up)
    leg = [leg_roles(st, st.chain(b), up) for b in legs[:2]]
    arm = [arm_roles(st, st.chain(b)) for b in arms[:2]]
    if None in leg or None in arm:
        return {}
    # Forward is where the toes (or feet) point; the left is up x forward.
    fwd = np.zeros(3)
    for hip, knee, ankle, toe in leg:
        tip = st.ends[toe] if toe is not None else st.ends[ankle]
        fwd += tip - rig.heads[ankle]
    fwd -= up * np.dot(fwd, up)
    conf = 0.6
    if np.linalg.norm(fwd) < 1e-6:
        fwd, conf = np.array([0.0, -1.0, 0.0]), 0.4          # Blender's convention: facing -Y
    left = np.cross(up, fwd / np.linalg.norm(fwd))
    sides = [(legs[0], legs[1], leg), (arms[0], arms[1], arm)]
    roles = {"WAIST": (waist, conf), "TORSO": (chest, conf)}
    for a, b, found in sides:
        flip = np.dot(rig.heads[st.sub[a]].mean(0) - rig.heads[st.sub[b]].mean(0), left) < 0
        named = {"LEFT": found[1] if flip else found[0], "RIGHT": found[0] if flip else found[1]}
        for side, bones in named.items():
            keys = ("HIP", "KNEE", "ANKLE", "FOOT") if found is leg else ("SHOULDER", "ELBOW", "WRIST")
            for key, bone in zip(keys, bones):
                if bone is not None:
                    roles[f"{key}_{side}"] = (bone, conf)
    # The spine runs from the waist up to the chest; ROOT is its first bone above the waist.
    path = st.ancestors(chest)
    if waist in path:
        spine = path[:path.index(waist)][::-1]
        if spine and spine[0] != chest:
            roles["ROOT"] = (spine[0], conf)
        elif spine:
            roles["ROOT"] = (chest, conf * 0.5)
    roles.update({r: (b, conf) for r, b in head_roles(st, chest, arms[:2], up).items()})
    return roles


def head_roles(st, chest, away, up):
    """{NECK, HEAD: bone} up the chain leaving the chest (not through the bones in `away`), or {}."""
    rig = st.rig
    kids = [k for k in st.kids[chest] if k not in away]
    if not kids:
        return {}
    top = max(kids, key=lambda k: np.dot(st.ends[st.chain(k)[-1]] - rig.heads[k], up))
    chain = st.chain(top)
    z = np.array([np.dot(rig.heads[k], up) for k in chain])
    high = max(z.max(), float(np.dot(st.ends[chain[-1]], up)))
    if high - z[0] < 1e-9:
        return {}
    if len(chain) == 1:
        return {"HEAD": chain[0]}
    limit = z[0] + 0.7 * (high - z[0])
    head = [k for k, zk in zip(chain[1:], z[1:]) if zk <= limit]
    return {"NECK": chain[0], "HEAD": head[-1] if head else chain[1]}
