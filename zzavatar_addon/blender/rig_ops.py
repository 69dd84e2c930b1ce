"""Operators for rigs made elsewhere: make an avatar of the selected armature, import a character, bone-map presets."""

import bpy
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..core.errors import ZZError
from .reporting import reports_errors


def selected_armature(context):
    """The one selected armature (or the active one when nothing is selected); ZZError otherwise."""
    arms = [o for o in context.selected_objects if o.type == "ARMATURE"]
    if not arms and context.active_object is not None and context.active_object.type == "ARMATURE":
        arms = [context.active_object]
    if len(arms) != 1:
        raise ZZError("select one armature to make a ZZavatar avatar of" if not arms else
                      f"{len(arms)} armatures are selected ({', '.join(o.name for o in arms[:3])}): select one")
    return arms[0]


class ZZAVATAR_OT_make_rig_avatar(bpy.types.Operator):
    """Map the selected armature's bones to ZZavatar's joints and drive it through its own pose channels"""

    bl_idname = "zzavatar.make_rig_avatar"
    bl_label = "Make ZZavatar Avatar"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        from .rig_driver import make_rig_avatar, vrm_map_of
        arm = selected_armature(context)
        bone_map = make_rig_avatar(arm, vrm=vrm_map_of(arm.zzavatar.source_obj or None))
        self.report({"INFO"}, f"'{arm.name}': {len(bone_map.bones)} of 25 joints mapped"
                    + (f", unmapped: {', '.join(bone_map.unmapped)}" if bone_map.unmapped else ""))
        return {"FINISHED"}


class ZZAVATAR_OT_import_character(bpy.types.Operator, ImportHelper):
    """Import a rigged character (glTF, GLB, VRM, FBX) with Blender's own importer and make it a ZZavatar avatar"""

    bl_idname = "zzavatar.import_character"
    bl_label = "Import Character as ZZavatar Avatar"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".glb"
    filter_glob: bpy.props.StringProperty(default="*.glb;*.gltf;*.vrm;*.fbx;*.dae", options={"HIDDEN"})

    @reports_errors
    def execute(self, context):
        from .character import import_character
        arm, bone_map = import_character(context, self.filepath)
        self.report({"INFO"}, f"Imported '{arm.name}': {len(bone_map.bones)} of 25 joints mapped")
        return {"FINISHED"}


class ZZAVATAR_OT_save_bone_map(bpy.types.Operator, ExportHelper):
    """Save the active avatar's bone map as a JSON preset"""

    bl_idname = "zzavatar.save_bone_map"
    bl_label = "Save Bone Map"
    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={"HIDDEN"})

    @reports_errors
    def execute(self, context):
        from ..core.bone_map import save_preset
        from .rig_driver import stored_map
        arm = selected_armature(context)
        bone_map = stored_map(arm)
        if bone_map is None:
            raise ZZError(f"armature '{arm.name}' has no bone map: use Make ZZavatar Avatar first")
        save_preset(bone_map, self.filepath)
        return {"FINISHED"}


class ZZAVATAR_OT_load_bone_map(bpy.types.Operator, ImportHelper):
    """Load a JSON bone-map preset onto the selected armature"""

    bl_idname = "zzavatar.load_bone_map"
    bl_label = "Load Bone Map"
    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={"HIDDEN"})

    @reports_errors
    def execute(self, context):
        from ..core.bone_map import load_preset
        from .rig_driver import make_rig_avatar
        arm = selected_armature(context)
        make_rig_avatar(arm, load_preset(self.filepath, [b.name for b in arm.data.bones]))
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(ZZAVATAR_OT_import_character.bl_idname,
                         text="Character as ZZavatar avatar (.glb/.gltf/.vrm/.fbx)")


def draw_bone_map(layout, obj):
    """The bone map of a rig avatar: a bone picker per template joint, the unmapped ones listed."""
    items = obj.zzavatar.bone_map
    row = layout.row(align=True)
    row.operator(ZZAVATAR_OT_make_rig_avatar.bl_idname, icon="ARMATURE_DATA",
                 text="Map Again" if len(items) else None)
    row.operator(ZZAVATAR_OT_load_bone_map.bl_idname, icon="IMPORT", text="")
    row.operator(ZZAVATAR_OT_save_bone_map.bl_idname, icon="EXPORT", text="")
    if not len(items):
        return
    box = layout.box()
    col = box.column(align=True)
    for item in items:
        r = col.row(align=True)
        r.prop_search(item, "bone", obj.data, "bones", text=item.name.title().replace("_", " "))
        if item.bone:
            r.label(text=f"{item.confidence:.2f}")
    unmapped = [i.name for i in items if not i.bone]
    if unmapped:
        box.label(text=f"Unmapped: {', '.join(unmapped)}", icon="INFO")


CLASSES = (ZZAVATAR_OT_make_rig_avatar, ZZAVATAR_OT_import_character, ZZAVATAR_OT_save_bone_map,
           ZZAVATAR_OT_load_bone_map)
MENUS = ((bpy.types.TOPBAR_MT_file_import, menu_import),)
