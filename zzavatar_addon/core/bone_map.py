"""The automatic bone map: template joints to a rig's bones, by a VRM's own map, by names, then by structure.

Each template joint (role) is the rig bone that starts there (see bone_names). A bone named
after a role counts when the hierarchy agrees (a forearm below its upper arm, a shin below
its thigh, sides on their own side); roles names leave open are filled from the structure
(bone_structure). Confidence: 1.0 from a VRM humanoid map or a name the structure agrees
with, 0.85 from a name alone, 0.6 from the structure alone (0.4 when the character's
facing had to be assumed). Presets are JSON: {"format": "zzavatar-bone-map", "bones": {role: bone}}.
"""

import json
from pathlib import Path

import numpy as np

from .bone_names import CENTRE, core_name, index_of, name_roles, split_side
from .bone_structure import Structure, head_roles, structure_roles
from .errors import ZZError
from .skeleton import JOINTS

PRESET_FORMAT = "zzavatar-bone-map"
# The 15 joints an OpenNI/NiTE skeleton has, as roles: head, neck (TORSO: the chest the neck and
# arms leave), torso (ROOT), shoulders, elbows, hands (the hand bone, at the wrist), hips, knees, feet.
ESSENTIAL = ("HEAD", "TORSO", "ROOT", "SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "SHOULDER_RIGHT",
             "ELBOW_RIGHT", "WRIST_RIGHT", "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "HIP_RIGHT", "KNEE_RIGHT",
             "ANKLE_RIGHT")
# The chains a role must lie below (its parent role in the template's bone order).
BELOW = {"ELBOW": "SHOULDER", "WRIST": "ELBOW", "HAND": "WRIST", "INDEX": "WRIST", "THUMB": "WRIST",
         "KNEE": "HIP", "ANKLE": "KNEE", "FOOT": "ANKLE"}
CENTRE_BELOW = {"ROOT": "WAIST", "TORSO": "ROOT", "NECK": "TORSO", "HEAD": "TORSO"}
_VRM = {"hips": "WAIST", "spine": "ROOT", "neck": "NECK", "head": "HEAD"}
for _side, _s in (("left", "LEFT"), ("right", "RIGHT")):
    _VRM.update({f"{_side}UpperArm": f"SHOULDER_{_s}", f"{_side}LowerArm": f"ELBOW_{_s}",
                 f"{_side}Hand": f"WRIST_{_s}", f"{_side}MiddleProximal": f"HAND_{_s}",
                 f"{_side}IndexProximal": f"INDEX_{_s}", f"{_side}ThumbMetacarpal": f"THUMB_{_s}",
                 f"{_side}ThumbProximal": f"THUMB_{_s}", f"{_side}UpperLeg": f"HIP_{_s}",
                 f"{_side}LowerLeg": f"KNEE_{_s}", f"{_side}Foot": f"ANKLE_{_s}", f"{_side}Toes": f"FOOT_{_s}"})
FINGERS = ("HAND", "INDEX", "THUMB")


class BoneMap:
    """Template joint -> bone name, a confidence per mapped joint and how each was found."""

    def __init__(self, bones, confidence=None, how=None):
        self.bones = {k: v for k, v in bones.items() if v}
        self.confidence = {k: float((confidence or {}).get(k, 1.0)) for k in self.bones}
        self.how = {k: (how or {}).get(k, "preset") for k in self.bones}

    @property
    def unmapped(self):
        """Template joints without a bone, in template order."""
        return [j for j in JOINTS if j not in self.bones]

    def missing_essential(self):
        return [j for j in ESSENTIAL if j not in self.bones]

    def to_json(self):
        return {"format": PRESET_FORMAT, "bones": {j: self.bones[j] for j in JOINTS if j in self.bones}}

    def __repr__(self):
        return f"<BoneMap {len(self.bones)} of {len(JOINTS)} joints>"


def save_preset(bone_map, path):
    """Write a bone map to a JSON preset file."""
    try:
        Path(path).write_text(json.dumps(bone_map.to_json(), indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        raise ZZError(f"cannot write: {exc.strerror or exc}", path) from None


def load_preset(path, bone_names=None):
    """A bone map from a JSON preset; with bone_names, every bone it names must be one of them."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ZZError(f"cannot read: {exc.strerror or exc}", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ZZError(f"not a JSON bone map ({exc})", path) from None
    bones = doc.get("bones") if isinstance(doc, dict) else None
    if not isinstance(bones, dict) or doc.get("format") != PRESET_FORMAT:
        raise ZZError(f"not a ZZavatar bone map (expected \"format\": \"{PRESET_FORMAT}\")", path)
    unknown = [k for k in bones if k not in JOINTS]
    if unknown:
        raise ZZError(f"bone map names unknown template joints: {', '.join(unknown)}", path)
    if bone_names is not None:
        absent = [f"{k}: '{v}'" for k, v in bones.items() if v not in set(bone_names)]
        if absent:
            raise ZZError(f"the armature has no bone {absent[0]}"
                          + (f" (and {len(absent) - 1} more)" if len(absent) > 1 else ""), path)
    return BoneMap(bones)


def _below(rig, bone, ancestor):
    i = rig.parents[rig.index[bone]]
    target = rig.index[ancestor]
    while i >= 0:
        if i == target:
            return True
        i = rig.parents[i]
    return False


def _rank(rig, i, score, deform):
    """Sort key among bones a name gives one role: score, deform bones, DEF- names, no copy number, depth."""
    name = rig.names[i]
    depth, p = 0, rig.parents[i]
    while p >= 0:
        depth, p = depth + 1, rig.parents[p]
    is_def = name.lower().startswith("def")
    helper = any(name.lower().startswith(x) for x in ("org", "mch", "ik", "fk")) or core_name(name).endswith(
        ("ik", "fk", "twist", "roll", "pole", "target", "end"))
    return (-score, not (deform is None or deform[i]), not is_def, helper, index_of(name) if
            name[-4:-3] in "._" else 0, depth)


def _by_names(rig, deform):
    """{role: bone index} from names alone (the best-ranked bone per role)."""
    options = {}
    for i, name in enumerate(rig.names):
        for role, score in name_roles(name):
            options.setdefault(role, []).append((_rank(rig, i, score, deform), i))
    return {role: min(found)[1] for role, found in options.items()}


def _consistent(rig, roles, found):
    """Drop name matches the hierarchy contradicts."""
    out = dict(found)
    changed = True
    while changed:
        changed = False
        for role, i in list(out.items()):
            key, _, side = role.partition("_")
            parent_key = BELOW.get(key) if side else CENTRE_BELOW.get(role)
            parent = f"{parent_key}_{side}" if side and parent_key else parent_key
            if parent and parent in out and not _below(rig, rig.names[i], rig.names[out[parent]]):
                del out[role]
                changed = True
    return out


def _left_axis(rig, roles):
    """The character's left (unit) from mapped left and right bones, or None."""
    d = np.zeros(3)
    for key in ("HIP", "SHOULDER", "KNEE", "ELBOW"):
        if f"{key}_LEFT" in roles and f"{key}_RIGHT" in roles:
            d += rig.heads[roles[f"{key}_LEFT"]] - rig.heads[roles[f"{key}_RIGHT"]]
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else None


def auto_map(rig, vrm=None, deform=None):
    """The BoneMap of a rig (core.rig.Rig); vrm: a VRM humanoid {bone: node name}; deform: per bone, whether it deforms."""
    bones, conf, how = {}, {}, {}
    for vrm_name, node in (vrm or {}).items():
        role = _VRM.get(vrm_name)
        if role is None and vrm_name in ("upperChest", "chest"):
            role = "TORSO"
            if vrm_name == "chest" and "upperChest" in vrm:
                continue
        if role and node in rig.index and role not in bones:
            bones[role], conf[role], how[role] = node, 1.0, "VRM humanoid map"
    structure = {}
    try:
        structure = structure_roles(rig)
    except (ValueError, IndexError, FloatingPointError):
        structure = {}
    named = _consistent(rig, None, _by_names(rig, deform))
    # Spine roles follow the structure (WAIST: where the legs leave; TORSO: where the arms leave).
    spine = _spine_from_limbs(rig, named)
    named.update(spine)
    for role, i in named.items():
        if role in bones:
            continue
        agree = role in structure and structure[role][0] == i
        bones[role], conf[role] = rig.names[i], (1.0 if agree else 0.85)
        how[role] = "name" + (" and structure" if agree else "")
    for role, (i, c) in structure.items():
        if role not in bones and rig.names[i] not in bones.values():
            bones[role], conf[role], how[role] = rig.names[i], c, "structure"
    _head_from_chest(rig, bones, conf, how)
    _check_sides(rig, bones, conf, how)
    # Fingers only where both sides have them.
    for key in FINGERS:
        if (f"{key}_LEFT" in bones) != (f"{key}_RIGHT" in bones):
            for side in ("LEFT", "RIGHT"):
                for d in (bones, conf, how):
                    d.pop(f"{key}_{side}", None)
    return BoneMap(bones, conf, how)


def _spine_from_limbs(rig, named):
    """WAIST, ROOT and TORSO from the named thighs and upper arms: their common ancestors and the path between."""
    out = {}
    chains = {}
    for key in ("HIP", "SHOULDER"):
        if f"{key}_LEFT" in named and f"{key}_RIGHT" in named:
            a = _ancestry(rig, named[f"{key}_LEFT"])
            b = set(_ancestry(rig, named[f"{key}_RIGHT"]))
            common = next((i for i in a[1:] if i in b), None)
            if common is not None:
                chains[key] = common
    waist = chains.get("HIP", named.get("WAIST"))
    chest = chains.get("SHOULDER", named.get("TORSO"))
    if waist is not None:
        out["WAIST"] = _deform_twin(rig, waist, named.get("WAIST"))
    if chest is not None:
        out["TORSO"] = _deform_twin(rig, chest, named.get("TORSO"))
    if waist is not None and chest is not None:
        waist, chest = out["WAIST"], out["TORSO"]
        path = _ancestry(rig, chest)
        if waist in path:
            spine = path[:path.index(waist)][::-1]
            if len(spine) >= 2:
                out["ROOT"] = _deform_twin(rig, spine[0], None)
    return out


def _head_from_chest(rig, bones, conf, how):
    """NECK and HEAD up the chain leaving the chest, where neither names nor the whole structure gave them."""
    if "HEAD" in bones or "TORSO" not in bones or "WAIST" not in bones:
        return
    chest, waist = rig.index[bones["TORSO"]], rig.index[bones["WAIST"]]
    up = rig.heads[chest] - rig.heads[waist]
    if np.linalg.norm(up) < 1e-9:
        return
    arms = set()
    for side in ("LEFT", "RIGHT"):
        if f"SHOULDER_{side}" in bones:
            arms.update(_ancestry(rig, rig.index[bones[f"SHOULDER_{side}"]]))
    found = head_roles(Structure(rig), chest, arms, up / np.linalg.norm(up))
    for role, i in found.items():
        if role not in bones and rig.names[i] not in bones.values():
            bones[role], conf[role], how[role] = rig.names[i], 0.5, "structure (from the chest)"


def _deform_twin(rig, i, named):
    """The DEF- bone of the same name where a rig keeps one beside an ORG-/MCH- bone."""
    name = rig.names[i]
    for prefix in ("ORG-", "MCH-"):
        if name.startswith(prefix) and "DEF-" + name[len(prefix):] in rig.index:
            return rig.index["DEF-" + name[len(prefix):]]
    return i


def _ancestry(rig, i):
    out = []
    while i >= 0:
        out.append(i)
        i = rig.parents[i]
    return out


def _check_sides(rig, bones, conf, how):
    """Swap left and right where the names say the opposite of the geometry's majority."""
    idx = {r: rig.index[b] for r, b in bones.items()}
    left = _left_axis(rig, idx)
    if left is None:
        return
    for key in ("SHOULDER", "ELBOW", "WRIST", "HIP", "KNEE", "ANKLE", "FOOT"):
        lk, rk = f"{key}_LEFT", f"{key}_RIGHT"
        if lk in idx and rk in idx and np.dot(rig.heads[idx[lk]] - rig.heads[idx[rk]], left) < 0:
            for d in (bones, conf, how):
                d[lk], d[rk] = d[rk], d[lk]
            conf[lk] = conf[rk] = min(conf[lk], conf[rk], 0.5)


def require_humanoid(bone_map, what="the armature"):
    """Raise a ZZError naming the essential joints a map lacks."""
    missing = bone_map.missing_essential()
    if missing:
        raise ZZError(f"{what} has no humanoid structure: no bone found for {', '.join(missing[:6])}"
                      + (f" and {len(missing) - 6} more" if len(missing) > 6 else ""))


def side_of(name):
    """LEFT, RIGHT or '' for a bone name (for the panel)."""
    side, _ = split_side(name)
    return "" if side == CENTRE else side
