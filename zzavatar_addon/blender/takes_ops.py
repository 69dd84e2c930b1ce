"""Takes in the panel: list, rename, delete, recover, bake onto avatars, export the baked Action."""

from pathlib import Path

import bpy
from bpy.app.handlers import persistent
from bpy_extras.io_utils import ExportHelper

from ..core.errors import ZZError
from ..session.settings import pipeline_settings
from . import runtime
from .reporting import cannot_run, reports_errors

NO_TAKE = "no take selected: pick one in the Takes list"


def _active_take(context):
    settings = context.scene.zzavatar
    if 0 <= settings.take_index < len(settings.takes):
        return settings.takes[settings.take_index]
    return None


class _NeedsTake:
    """Operators on the take selected in the list: unavailable, with the reason, without one."""

    @classmethod
    def poll(cls, context):
        return _active_take(context) is not None or cannot_run(cls, NO_TAKE)


# Rename Take File moves a file on disk, which Blender's undo does not: undo brings back the
# list's old path while the file keeps its new name. Files renamed this session are remembered
# (old, new), and after an undo or redo each listed take whose file is missing gets it back
# from the other name of its rename, so the file follows the list both ways.
_RENAMES = []


@persistent
def _files_follow_the_list(*_):
    for scene in bpy.data.scenes:
        for item in scene.zzavatar.takes:
            want = Path(item.path)
            if want.exists():
                continue
            for old, new in reversed(_RENAMES):
                other = new if want == old else old if want == new else None
                if other is not None and other.exists():
                    try:
                        other.rename(want)
                    except OSError as exc:   # no operator to report to: say it on the console
                        print(f"ZZavatar: cannot move {other} back to {want}: {exc.strerror}")
                    break


def register_handlers():
    for handlers in (bpy.app.handlers.undo_post, bpy.app.handlers.redo_post):
        if _files_follow_the_list not in handlers:
            handlers.append(_files_follow_the_list)


def unregister_handlers():
    for handlers in (bpy.app.handlers.undo_post, bpy.app.handlers.redo_post):
        if _files_follow_the_list in handlers:
            handlers.remove(_files_follow_the_list)


class ZZAVATAR_UL_takes(bpy.types.UIList):
    """Takes listed with their length."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon="REC")
        row.label(text=f"{item.duration:.1f} s")


class ZZAVATAR_UL_avatars(bpy.types.UIList):
    """Armatures of the scene, with their Driven box and user id."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname):
        row = layout.row(align=True)
        row.prop(item.zzavatar, "driven", text="")
        row.label(text=item.name, icon="ARMATURE_DATA")
        row.prop(item.zzavatar, "user_id", text="User")

    def filter_items(self, context, data, propname):
        objects = getattr(data, propname)
        flags = [self.bitflag_filter_item if o.type == "ARMATURE" else 0 for o in objects]
        return flags, []


class ZZAVATAR_OT_refresh_takes(bpy.types.Operator):
    """List the takes in the takes folder (unfinished ones too)"""

    bl_idname = "zzavatar.refresh_takes"
    bl_label = "Refresh Takes"

    @reports_errors
    def execute(self, context):
        from ..takes.format import read_take
        settings = context.scene.zzavatar
        known = {Path(t.path) for t in settings.takes}
        for path in sorted(runtime.takes_folder().glob("*.zztake")):
            if path in known:
                continue
            try:
                take = read_take(path)
            except ZZError as exc:      # one unreadable take is listed as a warning, not an error
                self.report({"WARNING"}, str(exc))
                continue
            item = settings.takes.add()
            item.name, item.path, item.samples, item.duration = path.stem, str(path), len(take), take.duration
            item.start_frame = int(take.header.get("meta", {}).get("start_frame", 1))
        for k in reversed(range(len(settings.takes))):
            if not Path(settings.takes[k].path).exists():
                settings.takes.remove(k)
        return {"FINISHED"}


class ZZAVATAR_OT_rename_take(_NeedsTake, bpy.types.Operator):
    """Rename the take's file after its name in the list (undo moves the file back)"""

    bl_idname = "zzavatar.rename_take"
    bl_label = "Rename Take File"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        item = _active_take(context)
        old = Path(item.path)
        new = old.with_name(bpy.path.clean_name(item.name) + old.suffix)
        if new.exists() and new != old:
            raise ZZError("a take with that name exists", new)
        old.rename(new)
        _RENAMES.append((old, new))
        item.path = str(new)
        return {"FINISHED"}


class ZZAVATAR_OT_delete_take(_NeedsTake, bpy.types.Operator):
    """Delete the take's file from disk (this cannot be undone)"""

    bl_idname = "zzavatar.delete_take"
    bl_label = "Delete Take"

    @reports_errors
    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    @reports_errors
    def execute(self, context):
        settings = context.scene.zzavatar
        Path(_active_take(context).path).unlink(missing_ok=True)
        settings.takes.remove(settings.take_index)
        settings.take_index = min(settings.take_index, len(settings.takes) - 1)
        return {"FINISHED"}


class ZZAVATAR_OT_recover_take(_NeedsTake, bpy.types.Operator):
    """Recover a take left unfinished by a crash: keep its intact samples and close it"""

    bl_idname = "zzavatar.recover_take"
    bl_label = "Recover Take"

    @reports_errors
    def execute(self, context):
        from ..takes.format import recover
        item = _active_take(context)
        result = recover(item.path)
        self.report({"INFO"}, f"{item.path}: kept {result.kept} samples, cut {result.torn_bytes} torn bytes")
        return {"FINISHED"}


class ZZAVATAR_OT_bake_take(_NeedsTake, bpy.types.Operator):
    """Bake the take onto the driven avatars as a new Action, with their current solver and filter"""

    bl_idname = "zzavatar.bake_take"
    bl_label = "Bake Take"
    bl_options = {"REGISTER", "UNDO"}

    zero_phase: bpy.props.BoolProperty(
        name="Zero Lag", default=True,
        description="Filter forwards and backwards (offline only): smooth without any lag")
    replace: bpy.props.BoolProperty(name="Replace Action", default=True,
                                    description="Assign the new Action; off: keep it beside (fake user) to pick later")
    punch_in: bpy.props.BoolProperty(
        name="Punch In", default=False,
        description="Replace only the keys in the frame range of the armature's current Action")
    frame_start: bpy.props.IntProperty(name="From", default=1, description="First frame punched in")
    frame_end: bpy.props.IntProperty(name="To", default=250, description="Last frame punched in")

    @reports_errors
    def invoke(self, context, event):
        scene = context.scene
        preview = scene.use_preview_range
        self.frame_start = scene.frame_preview_start if preview else scene.frame_start
        self.frame_end = scene.frame_preview_end if preview else scene.frame_end
        return self.execute(context)

    @reports_errors
    def execute(self, context):
        from ..session.settings import build_pipeline
        from ..takes.format import read_take
        from .bake import bake_take
        from .rig_driver import driver_for
        item = _active_take(context)
        armatures = runtime.driven_armatures(context.scene)
        if not armatures:
            raise ZZError("no avatar to bake onto: tick 'Driven' on an armature")
        wm = context.window_manager
        wm.progress_begin(0, 100 * len(armatures))
        status = getattr(context.workspace, "status_text_set", None)
        if status:
            status(f"ZZavatar: baking '{item.name}' onto {len(armatures)} avatar(s)...")
        try:
            take = read_take(item.path)
            for k, arm in enumerate(armatures):
                pipeline = build_pipeline(driver_for(arm).skeleton, **pipeline_settings(arm.zzavatar))
                uid = arm.zzavatar.user_id
                bake_take(arm, take, scene=context.scene, solver=pipeline, zero_phase=self.zero_phase,
                          interpolation=context.scene.zzavatar.interpolation, name=item.name,
                          start_frame=None if self.punch_in else item.start_frame, replace=self.replace,
                          frame_range=(self.frame_start, self.frame_end) if self.punch_in else None,
                          user_id=None if uid < 0 else uid,
                          progress=lambda f, k=k: wm.progress_update(int(100 * (k + f))))
        finally:
            wm.progress_end()
            if status:
                status(None)
        self.report({"INFO"}, f"Baked '{item.name}' onto {len(armatures)} avatar(s)")
        return {"FINISHED"}


class ZZAVATAR_OT_export_action_bvh(bpy.types.Operator, ExportHelper):
    """Export the active armature's Action (a baked take) to BVH"""

    bl_idname = "zzavatar.export_action_bvh"
    bl_label = "Export Baked Take (.bvh)"
    filename_ext = ".bvh"
    filter_glob: bpy.props.StringProperty(default="*.bvh", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return ((obj is not None and obj.type == "ARMATURE" and obj.animation_data is not None
                 and obj.animation_data.action is not None)
                or cannot_run(cls, "the active object must be an armature with a baked Action"))

    @reports_errors
    def execute(self, context):
        from .bake import export_action_bvh
        obj = context.active_object
        frames = export_action_bvh(obj, obj.animation_data.action, self.filepath)
        self.report({"INFO"}, f"Wrote {self.filepath} ({frames} frames)")
        return {"FINISHED"}


CLASSES = (ZZAVATAR_UL_takes, ZZAVATAR_UL_avatars, ZZAVATAR_OT_refresh_takes, ZZAVATAR_OT_rename_take,
           ZZAVATAR_OT_delete_take, ZZAVATAR_OT_recover_take, ZZAVATAR_OT_bake_take,
           ZZAVATAR_OT_export_action_bvh)
