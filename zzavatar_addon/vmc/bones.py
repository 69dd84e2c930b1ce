"""Unity's HumanBodyBones, their humanoid hierarchy, the 25 template joints on them, blend-shape names.

VMC names each bone as Unity's ``HumanBodyBones`` enum does (below in its order, LastBone
excluded). A bone's parent is the nearest of its humanoid ancestors that the sender sent
(Chest, UpperChest, Neck, shoulders, toes, eyes and fingers are optional in Unity).
"""

import numpy as np

_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Little")
_PHALANGES = ("Proximal", "Intermediate", "Distal")

HUMAN_BODY_BONES = (
    "Hips", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg", "LeftFoot", "RightFoot",
    "Spine", "Chest", "Neck", "Head", "LeftShoulder", "RightShoulder", "LeftUpperArm", "RightUpperArm",
    "LeftLowerArm", "RightLowerArm", "LeftHand", "RightHand", "LeftToes", "RightToes",
    "LeftEye", "RightEye", "Jaw",
) + tuple(f"{side}{f}{p}" for side in ("Left", "Right") for f in _FINGERS for p in _PHALANGES) + ("UpperChest",)
BONE_INDEX = {name: i for i, name in enumerate(HUMAN_BODY_BONES)}
# Case-insensitive lookup (senders differ in case); a fixed table: an unknown name allocates nothing.
BONE_LOOKUP = {name.lower(): i for i, name in enumerate(HUMAN_BODY_BONES)}
BONE_COUNT = len(HUMAN_BODY_BONES)


def _parents():
    """Bone name -> its humanoid ancestors, nearest first (the first one sent is its parent)."""
    nominal = {"Hips": None, "Spine": "Hips", "Chest": "Spine", "UpperChest": "Chest", "Neck": "UpperChest",
               "Head": "Neck", "Jaw": "Head", "LeftEye": "Head", "RightEye": "Head"}
    for side in ("Left", "Right"):
        nominal.update({f"{side}Shoulder": "UpperChest", f"{side}UpperArm": f"{side}Shoulder",
                        f"{side}LowerArm": f"{side}UpperArm", f"{side}Hand": f"{side}LowerArm",
                        f"{side}UpperLeg": "Hips", f"{side}LowerLeg": f"{side}UpperLeg",
                        f"{side}Foot": f"{side}LowerLeg", f"{side}Toes": f"{side}Foot"})
        for f in _FINGERS:
            parent = f"{side}Hand"
            for p in _PHALANGES:
                nominal[f"{side}{f}{p}"] = parent
                parent = f"{side}{f}{p}"
    out = {}
    for name in HUMAN_BODY_BONES:
        chain, p = [], nominal[name]
        while p is not None:
            chain.append(p)
            p = nominal[p]
        out[name] = tuple(chain)
    return out


PARENT_CANDIDATES = tuple(tuple(BONE_INDEX[p] for p in _parents()[name]) for name in HUMAN_BODY_BONES)
def _depth(i):
    d = 0
    while PARENT_CANDIDATES[i]:
        i = PARENT_CANDIDATES[i][0]
        d += 1
    return d


# Each bone's depth below Hips along its nearest ancestors (parents are always shallower).
DEPTH = np.array([_depth(i) for i in range(BONE_COUNT)])


class JointRule:
    """Where a template joint sits: the head of the first bone of `at` that was sent, else
    bone `extend`'s head pushed on by `factor` times its own offset from its parent, turned
    as the bone is (state inferred); the bone whose rotation is the joint's orientation."""

    def __init__(self, at, orient, extend=None, factor=0.0, mid=False):
        self.at = tuple(BONE_INDEX[b] for b in at)
        self.orient = tuple(BONE_INDEX[b] for b in orient)
        self.extend = None if extend is None else BONE_INDEX[extend]
        self.factor = factor
        self.mid = mid          # the mean of every bone of `at` (both eyes), not the first


def _rules():
    torso = ("UpperChest", "Chest", "Spine")
    rules = {
        "WAIST": JointRule(("Hips",), ("Hips",)),
        "ROOT": JointRule(("Chest", "Spine"), ("Spine",)),
        "TORSO": JointRule(("Neck",), torso),
        "NECK": JointRule(("Head",), ("Neck",) + torso),
        "HEAD": JointRule(("LeftEye", "RightEye"), ("Head",), extend="Head", factor=1.0, mid=True),
    }
    for side, key in (("Left", "LEFT"), ("Right", "RIGHT")):
        s = side
        rules[f"SHOULDER_{key}"] = JointRule((f"{s}UpperArm",), (f"{s}Shoulder",) + torso)
        rules[f"ELBOW_{key}"] = JointRule((f"{s}LowerArm",), (f"{s}UpperArm",))
        rules[f"WRIST_{key}"] = JointRule((f"{s}Hand",), (f"{s}LowerArm",))
        rules[f"HAND_{key}"] = JointRule((f"{s}MiddleProximal", f"{s}IndexProximal", f"{s}RingProximal"),
                                         (f"{s}Hand",), extend=f"{s}Hand", factor=0.35)
        rules[f"INDEX_{key}"] = JointRule((f"{s}MiddleDistal", f"{s}IndexDistal", f"{s}RingDistal"),
                                          (f"{s}MiddleProximal", f"{s}IndexProximal", f"{s}RingProximal"))
        rules[f"THUMB_{key}"] = JointRule((f"{s}ThumbDistal", f"{s}ThumbIntermediate"), (f"{s}ThumbProximal",))
        rules[f"HIP_{key}"] = JointRule((f"{s}UpperLeg",), ("Hips",))
        rules[f"KNEE_{key}"] = JointRule((f"{s}LowerLeg",), (f"{s}UpperLeg",))
        rules[f"ANKLE_{key}"] = JointRule((f"{s}Foot",), (f"{s}LowerLeg",))
        rules[f"FOOT_{key}"] = JointRule((f"{s}Toes",), (f"{s}Foot",))
    return rules


TEMPLATE_RULES = _rules()

# Blend-shape names looked up case-insensitively (VMC senders differ in case): VRM 0.x
# presets, VRM 1.0 expressions, and ARKit's 52 face blend shapes (PerfectSync).
_VRM0 = ("Neutral", "A", "I", "U", "E", "O", "Blink", "Blink_L", "Blink_R", "Joy", "Angry", "Sorrow",
         "Fun", "LookUp", "LookDown", "LookLeft", "LookRight")
_VRM1 = ("neutral", "aa", "ih", "ou", "ee", "oh", "blink", "blinkLeft", "blinkRight", "happy", "angry",
         "sad", "relaxed", "surprised", "lookUp", "lookDown", "lookLeft", "lookRight")
_ARKIT = tuple(
    f"{base}{side}" for base in ("eyeBlink", "eyeLookDown", "eyeLookIn", "eyeLookOut", "eyeLookUp",
                                 "eyeSquint", "eyeWide", "browDown", "cheekSquint", "mouthSmile",
                                 "mouthFrown", "mouthDimple", "mouthStretch", "mouthPress",
                                 "mouthLowerDown", "mouthUpperUp", "noseSneer") for side in ("Left", "Right")
) + ("jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker",
     "mouthLeft", "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
     "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff", "tongueOut")
BLEND_SHAPES = tuple(dict.fromkeys(_VRM0 + _VRM1 + _ARKIT))
BLEND_LOOKUP = {}
for _i, _name in enumerate(BLEND_SHAPES):
    BLEND_LOOKUP.setdefault(_name.lower(), _i)
# What a VMC take keeps beyond the template (takes.format.TakeWriter's bones and blend_shapes).
TAKE_LAYOUT = {"bones": HUMAN_BODY_BONES, "blend_shapes": BLEND_SHAPES}
