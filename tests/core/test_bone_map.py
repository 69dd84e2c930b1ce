"""The automatic bone map on real rigs (expected answers written by hand), by names, by structure, by a VRM's map."""

import json

import numpy as np
import pytest

from zzavatar_addon.core.bone_map import (ESSENTIAL, BoneMap, auto_map, load_preset, require_humanoid,
                                          save_preset)
from zzavatar_addon.core.bone_names import core_name, split_side
from zzavatar_addon.core.bvh_format import read_bvh
from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.core.gltf_skeleton import gltf_rig
from zzavatar_addon.core.rig import Rig, rig_from_bvh

from ..conftest import shared_file


def _side(left, right, **centre):
    """An expected answer: centre roles, then (shoulder, elbow, wrist, hip, knee, ankle) per side."""
    out = dict(centre)
    for side, names in (("LEFT", left), ("RIGHT", right)):
        for key, name in zip(("SHOULDER", "ELBOW", "WRIST", "HIP", "KNEE", "ANKLE"), names):
            out[f"{key}_{side}"] = name
    return out


EXPECTED = {
    "metarig": _side(("upper_arm.L", "forearm.L", "hand.L", "thigh.L", "shin.L", "foot.L"),
                     ("upper_arm.R", "forearm.R", "hand.R", "thigh.R", "shin.R", "foot.R"),
                     HEAD="spine.005", TORSO="spine.003", ROOT="spine.001"),
    "kaykit": _side(("upperarm.l", "lowerarm.l", "wrist.l", "upperleg.l", "lowerleg.l", "foot.l"),
                    ("upperarm.r", "lowerarm.r", "wrist.r", "upperleg.r", "lowerleg.r", "foot.r"),
                    HEAD="head", TORSO="chest", ROOT="spine"),
    "vrm": _side(("upper_arm.L", "lower_arm.L", "hand.L", "upper_leg.L", "lower_leg.L", "foot.L"),
                 ("upper_arm.R", "lower_arm.R", "hand.R", "upper_leg.R", "lower_leg.R", "foot.R"),
                 HEAD="head", TORSO="chest", ROOT="spine"),
    "mixamo": {k: "mixamorig:" + v for k, v in _side(
        ("LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot"),
        ("RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg", "RightFoot"),
        HEAD="Head", TORSO="Spine2", ROOT="Spine").items()},
    "cmu": _side(("LeftArm", "LeftForeArm", "LeftHand", "LeftUpLeg", "LeftLeg", "LeftFoot"),
                 ("RightArm", "RightForeArm", "RightHand", "RightUpLeg", "RightLeg", "RightFoot"),
                 HEAD="Head", TORSO="Spine1", ROOT="LowerBack"),
}
# Beyond the 15: where the hips, neck and toes are and what the metarig's unnamed neck is.
EXTRA = {
    "metarig": {"WAIST": "spine", "NECK": "spine.004", "FOOT_LEFT": "toe.L", "HAND_LEFT": "f_middle.01.L"},
    "kaykit": {"WAIST": "hips", "FOOT_RIGHT": "toes.r"},
    "vrm": {"WAIST": "hips", "NECK": "neck", "THUMB_LEFT": "thumb_proximal.L"},
    "mixamo": {"WAIST": "mixamorig:Hips", "NECK": "mixamorig:Neck", "INDEX_RIGHT": "mixamorig:RightHandIndex1"},
    "cmu": {"WAIST": "Hips", "FOOT_LEFT": "LeftToeBase"},
}


def _load(which):
    if which == "metarig":
        return gltf_rig(shared_file("rigs", "metarig_male_base_mesh.glb"))
    if which == "kaykit":
        folder = shared_file("rigs", "kaykit_manny")
        return gltf_rig(next(folder.glob("*.gltf")))
    if which == "vrm":
        return gltf_rig(shared_file("rigs", "vrm1_debug_robot.vrm"))
    name = {"mixamo": "mixamo_names_freebvh.bvh", "cmu": "cmu_13_26_wave.bvh"}[which]
    return rig_from_bvh(read_bvh(shared_file("bvh", name))), {}


def _scrambled(rig):
    """The same skeleton with every name replaced by joint_<n> in a shuffled numbering."""
    order = np.random.default_rng(7).permutation(len(rig))
    names = [f"joint_{order[i]}" for i in range(len(rig))]
    return Rig(names, rig.heads, rig.tails, rig.parents), dict(zip(rig.names, names))


@pytest.mark.parametrize("which", sorted(EXPECTED))
def test_finds_the_fifteen_joints(which):
    rig, vrm = _load(which)
    bone_map = auto_map(rig, vrm)
    want = {**EXPECTED[which], **EXTRA[which]}
    got = {k: bone_map.bones.get(k) for k in want}
    assert got == want
    assert set(ESSENTIAL) <= set(bone_map.bones)
    assert all(0.0 < bone_map.confidence[k] <= 1.0 for k in bone_map.bones)


def test_vrm_map_comes_from_the_file():
    rig, vrm = _load("vrm")
    assert vrm["leftUpperArm"] == "upper_arm.L"
    bone_map = auto_map(rig, vrm)
    assert bone_map.how["SHOULDER_LEFT"] == "VRM humanoid map"
    assert bone_map.confidence["SHOULDER_LEFT"] == 1.0


@pytest.mark.parametrize("which", ["metarig", "kaykit", "mixamo", "cmu", "vrm"])
def test_structure_alone_when_names_say_nothing(which):
    rig, _ = _load(which)
    plain, renamed = _scrambled(rig)
    bone_map = auto_map(plain)
    want = {k: renamed[v] for k, v in EXPECTED[which].items()}
    assert {k: bone_map.bones.get(k) for k in want} == want
    assert all(bone_map.how[k] == "structure" and bone_map.confidence[k] <= 0.6 for k in want)


# Other conventions, put on the Mixamo skeleton's bones: (rename table, expected 15).
CONVENTIONS = {
    "unreal": {"Hips": "pelvis", "Spine": "spine_01", "Spine1": "spine_02", "Spine2": "spine_03",
               "Neck": "neck_01", "Head": "head", "LeftShoulder": "clavicle_l", "LeftArm": "upperarm_l",
               "LeftForeArm": "lowerarm_l", "LeftHand": "hand_l", "LeftUpLeg": "thigh_l", "LeftLeg": "calf_l",
               "LeftFoot": "foot_l", "LeftToeBase": "ball_l"},
    "max_biped": {"Hips": "Bip01 Pelvis", "Spine": "Bip01 Spine", "Spine1": "Bip01 Spine1",
                  "Spine2": "Bip01 Spine2", "Neck": "Bip01 Neck", "Head": "Bip01 Head",
                  "LeftShoulder": "Bip01 L Clavicle", "LeftArm": "Bip01 L UpperArm",
                  "LeftForeArm": "Bip01 L Forearm", "LeftHand": "Bip01 L Hand", "LeftUpLeg": "Bip01 L Thigh",
                  "LeftLeg": "Bip01 L Calf", "LeftFoot": "Bip01 L Foot", "LeftToeBase": "Bip01 L Toe0"},
    "vroid": {"Hips": "J_Bip_C_Hips", "Spine": "J_Bip_C_Spine", "Spine1": "J_Bip_C_Chest",
              "Spine2": "J_Bip_C_UpperChest", "Neck": "J_Bip_C_Neck", "Head": "J_Bip_C_Head",
              "LeftShoulder": "J_Bip_L_Shoulder", "LeftArm": "J_Bip_L_UpperArm",
              "LeftForeArm": "J_Bip_L_LowerArm", "LeftHand": "J_Bip_L_Hand", "LeftUpLeg": "J_Bip_L_UpperLeg",
              "LeftLeg": "J_Bip_L_LowerLeg", "LeftFoot": "J_Bip_L_Foot", "LeftToeBase": "J_Bip_L_ToeBase"},
    "mmd": {"Hips": "下半身", "Spine": "上半身", "Spine1": "上半身1", "Spine2": "上半身2", "Neck": "首",
            "Head": "頭", "LeftShoulder": "左肩", "LeftArm": "左腕", "LeftForeArm": "左ひじ",
            "LeftHand": "左手首", "LeftUpLeg": "左足", "LeftLeg": "左ひざ", "LeftFoot": "左足首",
            "LeftToeBase": "左つま先"},
    "daz": {"Hips": "hip", "Spine": "abdomenLower", "Spine1": "abdomenUpper", "Spine2": "chestUpper",
            "Neck": "neckLower", "Head": "head", "LeftShoulder": "lCollar", "LeftArm": "lShldrBend",
            "LeftForeArm": "lForearmBend", "LeftHand": "lHand", "LeftUpLeg": "lThighBend", "LeftLeg": "lShin",
            "LeftFoot": "lFoot", "LeftToeBase": "lToe"},
    "character_creator": {"Hips": "CC_Base_Hip", "Spine": "CC_Base_Waist", "Spine1": "CC_Base_Spine01",
                          "Spine2": "CC_Base_Spine02", "Neck": "CC_Base_NeckTwist01", "Head": "CC_Base_Head",
                          "LeftShoulder": "CC_Base_L_Clavicle", "LeftArm": "CC_Base_L_Upperarm",
                          "LeftForeArm": "CC_Base_L_Forearm", "LeftHand": "CC_Base_L_Hand",
                          "LeftUpLeg": "CC_Base_L_Thigh", "LeftLeg": "CC_Base_L_Calf", "LeftFoot": "CC_Base_L_Foot",
                          "LeftToeBase": "CC_Base_L_ToeBase"},
    "auto_rig_pro": {"Hips": "root.x", "Spine": "spine_01.x", "Spine1": "spine_02.x", "Spine2": "spine_03.x",
                     "Neck": "neck.x", "Head": "head.x", "LeftShoulder": "shoulder.l", "LeftArm": "arm_stretch.l",
                     "LeftForeArm": "forearm_stretch.l", "LeftHand": "hand.l", "LeftUpLeg": "thigh_stretch.l",
                     "LeftLeg": "leg_stretch.l", "LeftFoot": "foot.l", "LeftToeBase": "toes_01.l"},
}
_RIGHT = {"clavicle_l": "clavicle_r", "upperarm_l": "upperarm_r", "lowerarm_l": "lowerarm_r", "hand_l": "hand_r",
          "thigh_l": "thigh_r", "calf_l": "calf_r", "foot_l": "foot_r", "ball_l": "ball_r"}


def _right(name):
    if name in _RIGHT:
        return _RIGHT[name]
    if name[:1] == "l" and name[1:2].isupper():
        return "r" + name[1:]
    if name.endswith(".l"):
        return name[:-2] + ".r"
    return name.replace(" L ", " R ").replace("_L_", "_R_").replace("左", "右")


@pytest.mark.parametrize("convention", sorted(CONVENTIONS))
def test_other_naming_conventions(convention):
    rig, _ = _load("mixamo")
    table = {}
    for short, new in CONVENTIONS[convention].items():
        table["mixamorig:" + short] = new
        if short.startswith("Left"):
            table["mixamorig:Right" + short[4:]] = _right(new)
    # Fingers and ends keep scrambled names: only the body bones carry the convention.
    names = [table.get(n, f"Bone.{i:03d}") for i, n in enumerate(rig.names)]
    renamed = Rig(names, rig.heads, rig.tails, rig.parents)
    bone_map = auto_map(renamed)
    want = {k: table[v] for k, v in EXPECTED["mixamo"].items()}
    assert {k: bone_map.bones.get(k) for k in want} == want


def test_side_markers_and_prefixes():
    cases = {"upper_arm.L": ("LEFT", "upperarm"), "hand_l": ("LEFT", "hand"), "LeftArm": ("LEFT", "arm"),
             "L_Thigh": ("LEFT", "thigh"), "mixamorig:RightForeArm": ("RIGHT", "forearm"),
             "DEF-forearm.R.001": ("RIGHT", "forearm"), "左腕": ("LEFT", "腕"), "Bip01 R Calf": ("RIGHT", "calf"),
             "LThumb": ("LEFT", "thumb"), "Leg": ("", "leg"), "LowerBack": ("", "lowerback"),
             "spine.003": ("", "spine")}
    for name, (side, core) in cases.items():
        assert (split_side(name)[0], core_name(name)) == (side, core), name


def test_names_the_hierarchy_contradicts_are_not_taken():
    rig, _ = _load("kaykit")
    # Swap the names of the left forearm and the left shin: each now sits where the other belongs.
    names = list(rig.names)
    a, b = names.index("lowerarm.l"), names.index("lowerleg.l")
    names[a], names[b] = "lowerleg.l", "lowerarm.l"
    bone_map = auto_map(Rig(names, rig.heads, rig.tails, rig.parents))
    assert bone_map.bones["ELBOW_LEFT"] == "lowerleg.l" and bone_map.how["ELBOW_LEFT"] == "structure"
    assert bone_map.bones["KNEE_LEFT"] == "lowerarm.l" and bone_map.how["KNEE_LEFT"] == "structure"


def _chain(n):
    heads = np.array([[0, 0, 0.3 * i] for i in range(n)], float)
    return Rig([f"Bone.{i:03d}" for i in range(n)], heads, heads + [0, 0, 0.3], [i - 1 for i in range(n)])


def _spider():
    names, heads, tails, parents = ["body"], [[0, 0, 0.5]], [[0, 0, 0.6]], [-1]
    for k in range(8):
        a = 2 * np.pi * k / 8
        out = np.array([np.cos(a), np.sin(a), 0.0])
        p = 0
        for s in range(3):
            h = np.array([0, 0, 0.5]) + out * (0.1 + 0.3 * s) - [0, 0, 0.15 * s]
            names.append(f"leg{k}_{s}")
            heads.append(h)
            tails.append(h + out * 0.3 - [0, 0, 0.15])
            parents.append(p)
            p = len(names) - 1
    return Rig(names, heads, tails, parents)


@pytest.mark.parametrize("rig", [_chain(4), _spider()], ids=["chain of 4", "spider"])
def test_no_humanoid_structure_is_refused(rig):
    bone_map = auto_map(rig)
    with pytest.raises(ZZError, match="no humanoid structure"):
        require_humanoid(bone_map)


def test_presets_round_trip_and_check_bones(tmp_path):
    rig, _ = _load("kaykit")
    bone_map = auto_map(rig)
    path = tmp_path / "kaykit.json"
    save_preset(bone_map, path)
    assert json.loads(path.read_text())["format"] == "zzavatar-bone-map"
    back = load_preset(path, rig.names)
    assert back.bones == bone_map.bones
    doc = json.loads(path.read_text())
    doc["bones"]["HEAD"] = "no_such_bone"
    path.write_text(json.dumps(doc))
    with pytest.raises(ZZError, match="no bone HEAD: 'no_such_bone'"):
        load_preset(path, rig.names)
    path.write_text("{}")
    with pytest.raises(ZZError, match="not a ZZavatar bone map"):
        load_preset(path)
    assert BoneMap({"HEAD": "head"}).unmapped[0] == "WAIST"
