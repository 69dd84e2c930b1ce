"""The ZZavatar sidebar panel in the 3D viewport."""

import bpy

from ..session import catalog
from . import runtime
from .rig_ops import draw_bone_map


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ZZavatar"


class ZZAVATAR_PT_main(_Panel, bpy.types.Panel):
    """Source, session controls and status."""

    bl_label = "ZZavatar"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.zzavatar
        rt = runtime.current()
        col = layout.column()
        col.enabled = rt is None
        col.prop(settings, "source")
        if settings.source == "KINECT":
            col.prop(settings, "emulate")
        elif settings.source in ("VMC", "NIMATE"):
            row = col.row(align=True)
            row.prop(settings, "vmc_host")
            row.prop(settings, "vmc_port" if settings.source == "VMC" else "nimate_port")
            if settings.vmc_host.strip() not in ("127.0.0.1", "localhost", "::1", ""):
                col.label(text="Other machines on the network can send to this port", icon="ERROR")
        else:
            col.prop(settings, "source_path")
            row = col.row(align=True)
            row.prop(settings, "speed")
            row.prop(settings, "loop", toggle=True)
        row = col.row(align=True)
        row.prop(settings, "vmc_send")
        sub = row.row(align=True)
        sub.enabled = settings.vmc_send
        sub.prop(settings, "vmc_send_to", text="")
        row = layout.row(align=True)
        row.scale_y = 1.4
        if rt is None:
            row.operator("zzavatar.start", icon="PLAY")
        else:
            row.operator("zzavatar.stop", icon="PAUSE")
            recording = rt.session.recorder is not None
            row.operator("zzavatar.record", icon="REC", text="Stop Recording" if recording else "Record",
                         depress=recording)
        row = layout.row(align=True)
        row.operator("zzavatar.calibrate", icon="ARMATURE_DATA")
        row.operator("zzavatar.next_avatar", icon="FORWARD", text="Next")
        row = layout.row(align=True)
        row.operator("zzavatar.toggle_debug", icon="BONE_DATA", depress=settings.debug_view)
        row.operator("zzavatar.next_background", icon="IMAGE_BACKGROUND", text="Background")
        layout.prop(settings, "on_stop")
        if rt is not None:
            box = layout.box()
            s = rt.session.stats
            source = rt.session.source
            box.label(text=f"{source.kind}: {source.status}",
                      icon="CHECKMARK" if source.is_tracking(None) else "ERROR")
            for name, detector in rt.session.facing():
                box.label(text=f"{name}: {detector.describe()}",
                          icon="USER" if detector.facing_sensor else "LOOP_BACK")
            box.label(text=f"{s.fps:.0f} fps, latency {s.latency_ms:.1f} ms")
            box.label(text=f"samples {s.samples}, dropped {source.stats.dropped}, work {s.work_ms:.2f} ms")
            if rt.session.recorder is not None:
                box.label(text=f"recording: {s.recorded} samples", icon="REC")
            for sender in rt.session.senders:
                box.label(text=f"sending VMC to {sender.address}: {sender.sender.frames} frames"
                          + (f", error: {sender.error}" if sender.error else ""), icon="EXPORT")


class ZZAVATAR_PT_avatars(_Panel, bpy.types.Panel):
    """The avatars and the active one's solver and filter (editable live)."""

    bl_label = "Avatars"
    bl_parent_id = "ZZAVATAR_PT_main"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        layout.template_list("ZZAVATAR_UL_avatars", "", scene, "objects", scene.zzavatar, "avatar_index", rows=3)
        obj = context.active_object
        if obj is None or obj.type != "ARMATURE":
            layout.label(text="Select an avatar's armature to edit its settings")
            return
        s = obj.zzavatar
        col = layout.column()
        col.use_property_split = True
        col.prop(s, "solver")
        col.prop(s, "facing")
        col.prop(s, "follow_position")
        col.prop(s, "filter")
        for param in catalog.find(catalog.FILTERS, s.filter).params:
            col.prop(s, param.name)
        row = col.row(heading="Dead Band")
        row.prop(s, "use_threshold", text="")
        sub = row.row()
        sub.active = s.use_threshold
        sub.prop(s, "threshold", text="")
        layout.label(text="Bone Map")
        draw_bone_map(layout, obj)


class ZZAVATAR_PT_takes(_Panel, bpy.types.Panel):
    """Recorded takes: bake, rename, delete, export."""

    bl_label = "Takes"
    bl_parent_id = "ZZAVATAR_PT_main"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.zzavatar
        layout.prop(settings, "record_with_playback")
        layout.prop(settings, "interpolation")
        row = layout.row()
        row.template_list("ZZAVATAR_UL_takes", "", settings, "takes", settings, "take_index", rows=3)
        col = row.column(align=True)
        col.operator("zzavatar.refresh_takes", icon="FILE_REFRESH", text="")
        col.operator("zzavatar.delete_take", icon="TRASH", text="")
        col.operator("zzavatar.rename_take", icon="SORTALPHA", text="")
        col.operator("zzavatar.recover_take", icon="RECOVER_LAST", text="")
        row = layout.row(align=True)
        row.operator("zzavatar.bake_take", icon="ACTION")
        row.operator("zzavatar.export_action_bvh", icon="EXPORT", text="Export BVH")


CLASSES = (ZZAVATAR_PT_main, ZZAVATAR_PT_avatars, ZZAVATAR_PT_takes)
