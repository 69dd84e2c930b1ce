"""Sensor joint sets mapped onto the template, each with the template joints it lacks."""

from .skeleton import INDEX, JOINTS


class JointMap:
    """A sensor's joint names in its own index order, and their template joints."""

    def __init__(self, kind, pairs):
        self.kind = kind
        self.source_names = tuple(s for s, _ in pairs)
        self.template_names = tuple(t for _, t in pairs)
        self.template_index = tuple(INDEX[t] for t in self.template_names)
        self.missing = tuple(j for j in JOINTS if j not in self.template_names)

    def __len__(self):
        return len(self.source_names)

    def to_template(self, source_index):
        """Template joint index of a source joint index."""
        return self.template_index[source_index]


KINECT_V2 = JointMap("kinect_v2", list(zip((
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight"), JOINTS)))

# Kinect for Windows SDK 1.x NUI_SKELETON_POSITION_INDEX order.
KINECT_V1_SDK = JointMap("kinect_v1_sdk", [
    ("HipCenter", "WAIST"), ("Spine", "ROOT"), ("ShoulderCenter", "TORSO"), ("Head", "HEAD"),
    ("ShoulderLeft", "SHOULDER_LEFT"), ("ElbowLeft", "ELBOW_LEFT"),
    ("WristLeft", "WRIST_LEFT"), ("HandLeft", "HAND_LEFT"),
    ("ShoulderRight", "SHOULDER_RIGHT"), ("ElbowRight", "ELBOW_RIGHT"),
    ("WristRight", "WRIST_RIGHT"), ("HandRight", "HAND_RIGHT"),
    ("HipLeft", "HIP_LEFT"), ("KneeLeft", "KNEE_LEFT"), ("AnkleLeft", "ANKLE_LEFT"), ("FootLeft", "FOOT_LEFT"),
    ("HipRight", "HIP_RIGHT"), ("KneeRight", "KNEE_RIGHT"),
    ("AnkleRight", "ANKLE_RIGHT"), ("FootRight", "FOOT_RIGHT"),
])

# OpenNI / NiTE 15 joints as SimpleOpenNI lists them. NiTE's NECK sits between the
# shoulders (SpineShoulder), its TORSO mid-spine, its HAND at the wrist-hand and its FOOT at the ankle.
OPENNI = JointMap("openni", [
    ("HEAD", "HEAD"), ("NECK", "TORSO"), ("TORSO", "ROOT"),
    ("LEFT_SHOULDER", "SHOULDER_LEFT"), ("LEFT_ELBOW", "ELBOW_LEFT"), ("LEFT_HAND", "HAND_LEFT"),
    ("RIGHT_SHOULDER", "SHOULDER_RIGHT"), ("RIGHT_ELBOW", "ELBOW_RIGHT"), ("RIGHT_HAND", "HAND_RIGHT"),
    ("LEFT_HIP", "HIP_LEFT"), ("LEFT_KNEE", "KNEE_LEFT"), ("LEFT_FOOT", "ANKLE_LEFT"),
    ("RIGHT_HIP", "HIP_RIGHT"), ("RIGHT_KNEE", "KNEE_RIGHT"), ("RIGHT_FOOT", "ANKLE_RIGHT"),
])

MAPS = {m.kind: m for m in (KINECT_V2, KINECT_V1_SDK, OPENNI)}

# The Azure Kinect Body Tracking SDK's 32 joints in k4abt_joint_id_t order (Orbbec Femto's SDK
# keeps them), read by motion.azure_kinect.
AZURE_KINECT_JOINTS = (
    "PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK",
    "CLAVICLE_LEFT", "SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT",
    "CLAVICLE_RIGHT", "SHOULDER_RIGHT", "ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT",
    "THUMB_RIGHT",
    "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT",
    "HEAD", "NOSE", "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT", "EAR_RIGHT",
)
