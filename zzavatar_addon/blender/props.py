"""Settings stored on the data they belong to: one namespaced property group per ID type."""

import bpy

from ..session import catalog

FILTER_ITEMS = catalog.enum_items(catalog.FILTERS)
SOLVER_ITEMS = catalog.enum_items(catalog.SOLVERS)
FACING_ITEMS = catalog.enum_items(catalog.FACINGS)
SOURCE_ITEMS = (
    ("TAKE", "Take", "A take recorded by ZZavatar (.zztake)"),
    ("CSV", "Kinect v2 CSV", "A Kinect v2 body-tracking CSV: timestamp and 25 x (x, y, z, state)"),
    ("BVH", "BVH motion", "Any BVH motion, played as joint positions"),
    ("AZURE", "Azure Kinect JSON", "An Azure Kinect / Orbbec Femto body-tracking JSON (offline_processor's); "
                                   "their CSVs with a header row play as CSV"),
    ("KINECT", "Kinect v1", "A Kinect v1 over USB (depth-based tracking)"),
    ("VMC", "VMC sender", "Any tracker sending the VMC protocol (OSC over UDP): XR Animator, "
                          "Webcam Motion Capture, ThreeDPoseTracker, MocapForAll, SlimeVR, mocopi ..."),
    ("NIMATE", "NI mate", "Delicode NI mate's Full Skeleton over OSC (its 15 joints; Basic or Basic + Orientation)"),
)


# No update/poll/get callbacks here: Blender 4.2's bpy module crashes at exit when a
# property holds a Python callback. The running session polls the settings instead.

class ZZAVATAR_PG_bone(bpy.types.PropertyGroup):
    """One template joint of a rig's bone map (name: the joint) and the bone that starts there."""

    bone: bpy.props.StringProperty(name="Bone", description="The armature's bone at this template joint")
    confidence: bpy.props.FloatProperty(name="Confidence", min=0.0, max=1.0,
                                        description="How sure the automatic map was (1: a name or the VRM map)")
    how: bpy.props.StringProperty(name="Found By", description="What found the bone: VRM map, name, structure")


class ZZAVATAR_PG_object(bpy.types.PropertyGroup):
    """ZZavatar settings of an avatar's armature object."""

    source_obj: bpy.props.StringProperty(
        name="Mesh file", subtype="FILE_PATH", description="OBJ file the avatar was imported from")
    source_skeleton: bpy.props.StringProperty(
        name="Skeleton file", subtype="FILE_PATH", description="Skeleton file (.bvh or .sk) of the avatar")
    driven: bpy.props.BoolProperty(
        name="Driven", default=True, description="Drive this avatar when the live session starts")
    user_id: bpy.props.IntProperty(
        name="User", default=-1, min=-1, description="Sensor user id to follow (-1: the first user seen)")
    solver: bpy.props.EnumProperty(name="Solver", items=SOLVER_ITEMS, default=catalog.DEFAULT_SOLVER,
                                   description="How joint positions become rotations")
    filter: bpy.props.EnumProperty(name="Filter", items=FILTER_ITEMS, default=catalog.DEFAULT_FILTER,
                                   description="Smoothing against jitter")
    use_threshold: bpy.props.BoolProperty(
        name="Dead Band", default=False,
        description="Hold a bone until it turns more than the threshold (the report's delta p)")
    facing: bpy.props.EnumProperty(name="Facing", items=FACING_ITEMS, default=catalog.DEFAULT_FACING)
    follow_position: bpy.props.BoolProperty(name="Follow Position", default=True,
                                            description="Move the avatar with the user's torso")
    bone_map: bpy.props.CollectionProperty(type=ZZAVATAR_PG_bone, name="Bone Map",
                                           description="Template joint to bone, for a rig made elsewhere")


def _property(param):
    """The Blender property of a catalogue setting (its type from its default)."""
    kw = {"name": param.label, "default": param.default, "description": param.description}
    if isinstance(param.default, bool):
        return bpy.props.BoolProperty(**kw)
    kw.update({k: getattr(param, k) for k in ("min", "max", "soft_max") if getattr(param, k) is not None})
    if param.subtype != "NONE":
        kw["subtype"] = param.subtype
    return (bpy.props.IntProperty if isinstance(param.default, int) else bpy.props.FloatProperty)(**kw)


# Every filter parameter and the dead band's threshold, from the catalogue.
ZZAVATAR_PG_object.__annotations__.update({p.name: _property(p) for p in catalog.PARAMETERS})


class ZZAVATAR_PG_take(bpy.types.PropertyGroup):
    """A take on disk, listed in the panel."""

    path: bpy.props.StringProperty(name="Path", subtype="FILE_PATH", description="The take file")
    samples: bpy.props.IntProperty(name="Samples", description="Samples in the take")
    duration: bpy.props.FloatProperty(name="Duration", subtype="TIME_ABSOLUTE", unit="TIME_ABSOLUTE",
                                      description="Length of the take in seconds")
    start_frame: bpy.props.IntProperty(name="Start Frame", default=1,
                                       description="Scene frame at which the take was recorded")


class ZZAVATAR_PG_scene(bpy.types.PropertyGroup):
    """ZZavatar settings of a scene: the source, the session and the takes."""

    source: bpy.props.EnumProperty(name="Source", items=SOURCE_ITEMS, default="TAKE",
                                   description="Where the joint positions come from")
    source_path: bpy.props.StringProperty(name="File", subtype="FILE_PATH",
                                          description="Take, CSV or BVH file to play")
    vmc_host: bpy.props.StringProperty(
        name="Listen On", default="127.0.0.1",
        description="Address the VMC receiver listens on: 127.0.0.1 takes senders on this machine only; "
                    "this machine's network address (or 0.0.0.0) lets other machines send to it")
    vmc_port: bpy.props.IntProperty(name="Port", default=39539, min=1, max=65535,
                                    description="UDP port the VMC receiver listens on (the protocol's 39539)")
    nimate_port: bpy.props.IntProperty(name="Port", default=7000, min=1, max=65535,
                                       description="UDP port NI mate's Full Skeleton sends to (7000 by default)")
    vmc_send: bpy.props.BoolProperty(
        name="Send VMC", default=False,
        description="Also send the performance as VMC bones to a VMC application (VSeeFace, Warudo, VMC ...)")
    vmc_send_to: bpy.props.StringProperty(
        name="To", default="127.0.0.1:39539",
        description="HOST:PORT of the VMC receiver the performance is sent to (its port is 39539 by default)")
    emulate: bpy.props.BoolProperty(name="Emulate", default=False,
                                    description="Use the built-in Kinect emulator instead of a device")
    speed: bpy.props.FloatProperty(name="Speed", default=1.0, min=0.05, max=10.0,
                                   description="Playback speed of a file source")
    loop: bpy.props.BoolProperty(name="Loop", default=True, description="Loop a file source")
    on_stop: bpy.props.EnumProperty(
        name="On Stop", default="REST",
        items=(("REST", "Rest Pose", "Put the avatars back in their rest pose"),
               ("KEEP", "Keep Pose", "Leave the last pose")))
    active_avatar: bpy.props.PointerProperty(
        name="Active Avatar", type=bpy.types.Object,
        description="The avatar the report's Next key moves from")
    debug_view: bpy.props.BoolProperty(name="Debug View", default=False,
                                       description="Draw the sensor's skeleton over the viewport")
    background: bpy.props.EnumProperty(
        name="Background", default="NONE",
        items=(("NONE", "None", "No background"),
               ("SENSOR", "Sensor", "The sensor's colour image behind the avatar"),
               ("DEPTH", "Sensor Depth", "The sensor's depth image behind the avatar"),
               ("IMAGE", "Image", "A chosen image behind the avatar")))
    background_image: bpy.props.PointerProperty(name="Image", type=bpy.types.Image,
                                                description="Image drawn behind the avatar")
    interpolation: bpy.props.EnumProperty(
        name="Keys", default="LINEAR",
        items=(("LINEAR", "Linear", "Linear keys"), ("BEZIER", "Bezier", "Bezier keys")),
        description="Interpolation of baked keys")
    record_with_playback: bpy.props.BoolProperty(
        name="Play Timeline", default=False,
        description="Play the timeline (and its sound) while recording; the take lands on the frames played")
    avatar_index: bpy.props.IntProperty(name="Avatar", default=0)
    takes: bpy.props.CollectionProperty(type=ZZAVATAR_PG_take)
    take_index: bpy.props.IntProperty(name="Take", default=0)


# Property groups hold no methods either: Blender 4.2's bpy module also crashes at exit then.
CLASSES = (ZZAVATAR_PG_bone, ZZAVATAR_PG_object, ZZAVATAR_PG_take, ZZAVATAR_PG_scene)


def register_properties():
    """Attach the property groups to their ID types."""
    bpy.types.Object.zzavatar = bpy.props.PointerProperty(type=ZZAVATAR_PG_object)
    bpy.types.Scene.zzavatar = bpy.props.PointerProperty(type=ZZAVATAR_PG_scene)


def unregister_properties():
    """Remove what register_properties added."""
    del bpy.types.Scene.zzavatar
    del bpy.types.Object.zzavatar
