"""Bone names to template roles: naming conventions (case, separators, side markers, prefixes) over rigs.

A role is a template joint and means the rig bone that starts at that joint: SHOULDER_LEFT
is the left upper arm, ELBOW_LEFT the forearm, WRIST_LEFT the hand, HAND_LEFT the middle
finger's first bone, HIP_LEFT the thigh, KNEE_LEFT the shin, ANKLE_LEFT the foot, FOOT_LEFT
the toes; WAIST the hips (pelvis), ROOT the spine's first bone above it, TORSO the chest
the arms hang from, NECK and HEAD.
"""

import re

LEFT, RIGHT, CENTRE = "LEFT", "RIGHT", ""

# Prefixes of rigging tools and exporters, removed before matching (lower case, no separators).
PREFIXES = ("mixamorig", "def", "org", "bip01", "bip001", "bip", "ccbase", "jbipc", "jbipl", "jbipr",
            "jbip", "valvebipedbip01", "valvebiped", "characterbase", "rig", "armature", "skel", "joint")

# Side-free core names per role, most specific first: (exact names, names it may contain).
PATTERNS = {
    "WAIST": (("hips", "hip", "pelvis", "下半身", "腰", "cog"), ()),
    "HEAD": (("head", "頭"), ()),
    "NECK": (("neck", "neck1", "neck01", "necklower", "首"), ()),
    "TORSO": (("upperchest", "chest", "chestupper", "spine2", "spine3", "上半身2", "ribcage"), ()),
    "ROOT": (("spine", "spine1", "spine01", "lowerback", "abdomen", "abdomenlower", "上半身"), ()),
    "SHOULDER": (("upperarm", "uparm", "arm", "腕", "bicep", "shldrbend", "shldr"), ("upperarm",)),
    "ELBOW": (("forearm", "lowerarm", "elbow", "loarm", "ひじ", "forearmroll"), ("forearm", "lowerarm")),
    "WRIST": (("wrist", "hand", "手首"), ()),
    "HAND": (("handmiddle1", "middle1", "middleproximal", "middle01", "fmiddle01", "middlefinger1",
              "fingerbase", "中指1"), ("middle1", "middleproximal", "middle01")),
    "INDEX": (("handindex1", "index1", "indexproximal", "index01", "findex01", "indexfinger1", "人指1"),
              ("index1", "indexproximal", "index01")),
    "THUMB": (("handthumb1", "thumb1", "thumbproximal", "thumbmetacarpal", "thumb01", "thumb", "親指0",
               "親指1"), ("thumb1", "thumbmetacarpal", "thumb01")),
    "HIP": (("upleg", "upperleg", "thigh", "thighbend", "uleg", "足", "hip"), ("upperleg", "upleg", "thigh")),
    "KNEE": (("leg", "lowerleg", "shin", "calf", "knee", "loleg", "ひざ"), ("lowerleg", "shin", "calf")),
    "ANKLE": (("foot", "ankle", "足首"), ()),
    "FOOT": (("toebase", "toe", "toes", "toe0", "ball", "つま先"), ("toe",)),
}
SIDED = ("SHOULDER", "ELBOW", "WRIST", "HAND", "INDEX", "THUMB", "HIP", "KNEE", "ANKLE", "FOOT")

_SUFFIX = re.compile(r"(?:[._\- ])([LlRr])(?:[._\- ]?\d+)?$")          # upper_arm.L, hand_l, thigh.L.001
_PREFIX = re.compile(r"^([LlRr])(?:[._\- ])")                         # L_Arm, l-hand
_INNER = re.compile(r"(?:^|[._\- ])([LlRr])(?:[._\- ])")               # Bip01 L Thigh, J_Bip_L_UpperArm
_CAMEL = re.compile(r"^([LRlr])(?=[A-Z])")                           # LThumb, LHipJoint, lShldrBend (Daz)
_CENTRE = re.compile(r"[._](x|C|M)$")                                 # Auto-Rig Pro's head.x, spine_C
_WORD = re.compile(r"(left|right)", re.IGNORECASE)


def split_side(name):
    """(side, name without its side marker): side LEFT, RIGHT or CENTRE."""
    name = name.rsplit(":", 1)[-1]                                     # mixamorig:LeftArm
    if _CENTRE.search(name):
        return CENTRE, _CENTRE.sub("", name)
    for ch, side in (("左", LEFT), ("右", RIGHT)):
        if ch in name:
            return side, name.replace(ch, "")
    for pattern in (_SUFFIX, _PREFIX, _INNER, _CAMEL):
        m = pattern.search(name)
        if m:
            side = LEFT if m.group(1) in "Ll" else RIGHT
            return side, (name[:m.start(1)] + name[m.end(1):])
    m = _WORD.search(name)
    if m:
        return (LEFT if m.group(1).lower() == "left" else RIGHT), name[:m.start()] + name[m.end():]
    return CENTRE, name


def core_name(name):
    """A side-free name in lower case without separators, known prefixes or a copy's number."""
    _, rest = split_side(name)
    n = re.sub(r"[._\- ]\d{3}$", "", rest)                              # Blender's .001 copies
    n = "".join(c for c in n.lower() if c not in "_ -.")
    if n.endswith("stretch") and len(n) > len("stretch"):
        n = n[:-len("stretch")]
    for prefix in PREFIXES:
        if n.startswith(prefix) and len(n) > len(prefix):
            n = n[len(prefix):]
            break
    return n


def index_of(name):
    """The copy or segment number at the end of a name (spine.003 -> 3), 0 without one."""
    m = re.search(r"(\d+)$", name.rsplit(":", 1)[-1])
    return int(m.group(1)) if m else 0


def name_roles(name):
    """[(role, score)] a bone name suggests: 1.0 for an exact core name, 0.7 for a contained one."""
    side, _ = split_side(name)
    core = core_name(name)
    out = []
    for key, (exact, contained) in PATTERNS.items():
        sided = key in SIDED
        if sided != (side != CENTRE):
            continue
        role = f"{key}_{side}" if sided else key
        if core in exact:
            out.append((role, 1.0 - 0.01 * exact.index(core)))
        elif any(c in core for c in contained):
            out.append((role, 0.7))
    return out
