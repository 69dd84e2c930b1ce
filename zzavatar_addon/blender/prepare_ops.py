"""Prepare an avatar in Blender: Fit Skeleton (a mesh selected), Fit Again (joints moved), Finish.

Fit Skeleton puts an armature at the joints found and leaves it in edit mode, so the user can move
joints (bone tails); Fit Again fits once more, keeping the joints moved; Finish weights the skin,
makes the avatar in the template frame (as the avatar importer would) and writes its files. Run
from the UI, the fitting (pure numpy, seconds) works in a thread while a timer waits for it.
"""

import threading
from pathlib import Path

import bpy

from .reporting import cannot_run, report_error, reports_errors

UP_ITEMS = (("auto", "Automatic", "Found from the shape: the symmetry plane, the head and the soles"),
            ("x", "X", "The mesh stands along +X"), ("y", "Y", "The mesh stands along +Y"),
            ("z", "Z", "The mesh stands along +Z (Blender's up)"))
FACING_ITEMS = (("auto", "Automatic", "Found from the feet (the toes point forward)"),
                ("+y", "+Y", ""), ("-y", "-Y", "Blender's front view looks at a body facing -Y"),
                ("+x", "+X", ""), ("-x", "-X", ""))
MOVED = 1e-4          # a joint this far (share of the height) from where it was fitted was moved


def _fit_armature(context):
    obj = context.active_object
    from .prepare import FRAME_KEY
    return obj if obj is not None and obj.type == "ARMATURE" and FRAME_KEY in obj else None


class ZZAVATAR_OT_prepare_fit(bpy.types.Operator):
    """Fit the 25-joint skeleton inside the selected humanoid mesh; the armature opens in edit mode"""

    bl_idname = "zzavatar.prepare_fit"
    bl_label = "Fit Skeleton"
    bl_options = {"REGISTER", "UNDO"}

    up: bpy.props.EnumProperty(name="Up", items=UP_ITEMS, default="auto")
    facing: bpy.props.EnumProperty(name="Facing", items=FACING_ITEMS, default="auto")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return (obj is not None and obj.type == "MESH" and context.mode == "OBJECT") or cannot_run(
            cls, "select a mesh in object mode")

    @reports_errors
    def execute(self, context):
        from ..prepare.fit import fit_mesh
        from .prepare import mesh_of
        mesh = context.active_object
        self._finish(context, mesh, fit_mesh(mesh_of(mesh), self.up, self.facing))
        return {"FINISHED"}

    @reports_errors
    def invoke(self, context, event):
        from ..prepare.fit import fit_mesh
        from .prepare import mesh_of
        self._mesh = context.active_object
        data = mesh_of(self._mesh)
        self._result = {}

        def work():
            try:
                self._result["fit"] = fit_mesh(data, self.up, self.facing,
                                               lambda text: self._result.__setitem__("stage", text))
            except Exception as exc:      # handed to the main thread, reported there
                self._result["error"] = exc

        self._thread = threading.Thread(target=work, daemon=True, name="zzavatar-fit")
        self._thread.start()
        self._timer = context.window_manager.event_timer_add(0.1, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._thread.is_alive():
            context.workspace.status_text_set(f"ZZavatar: {self._result.get('stage', 'fitting')}...")
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)
        error = self._result.get("error")
        if error is not None:
            from ..core.errors import ZZError
            if isinstance(error, (ZZError, OSError)):
                return report_error(self, error)
            raise error
        try:
            self._finish(context, self._mesh, self._result["fit"])
        except Exception as exc:
            from ..core.errors import ZZError
            if isinstance(exc, (ZZError, OSError)):
                return report_error(self, exc)
            raise
        return {"FINISHED"}

    def _finish(self, context, mesh, fit):
        from .cleanup import nothing_left_on_error
        from .prepare import fitted_armature, left_out_lines
        with nothing_left_on_error():
            armature = fitted_armature(context, fit, mesh)
            for o in context.view_layer.objects:
                o.select_set(False)
            armature.select_set(True)
            context.view_layer.objects.active = armature
            bpy.ops.object.mode_set(mode="EDIT")
        for line in fit.notes[:-1] + left_out_lines(fit.skin.left_out, shown=3):
            self.report({"INFO"}, line)
        self.report({"INFO"}, f"Fitted '{mesh.name}' ({fit.notes[-1]}): move joints in edit mode, "
                              "then Fit Again or Finish")


class ZZAVATAR_OT_prepare_refit(bpy.types.Operator):
    """Fit the skeleton again, keeping the joints you moved where you put them"""

    bl_idname = "zzavatar.prepare_refit"
    bl_label = "Fit Again"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _fit_armature(context) is not None or cannot_run(cls, "the active object must be a fitted armature")

    @reports_errors
    def execute(self, context):
        import numpy as np

        from ..prepare.fit import fit_mesh
        from ..core.skeleton import JOINTS
        from .prepare import FRAME_KEY, frame_of, joints_of, mesh_of, set_joints, source_mesh
        armature = _fit_armature(context)
        mode = armature.mode
        if mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")     # edit bones reach the bones only now
        mesh = source_mesh(armature)
        frame = frame_of(armature)
        now = joints_of(armature)
        fitted = np.array(armature[FRAME_KEY]["joints"]).reshape(-1, 3)
        moved = np.linalg.norm(now - fitted, axis=1) > MOVED * frame.height
        hints = {JOINTS[i]: now[i] for i in np.flatnonzero(moved)}
        fit = fit_mesh(mesh_of(mesh), frame=frame, hints=hints)
        set_joints(context, armature, fit.joints)
        data = armature[FRAME_KEY]
        data["joints"] = fit.joints.ravel().tolist()
        armature[FRAME_KEY] = data
        bpy.ops.object.mode_set(mode="EDIT" if mode == "EDIT" else "OBJECT")
        self.report({"INFO"}, f"Fitted again, {len(hints)} joint{'s' if len(hints) != 1 else ''} kept where placed")
        return {"FINISHED"}


class ZZAVATAR_OT_prepare_finish(bpy.types.Operator):
    """Weight the skin to the fitted skeleton, make the avatar and write its OBJ, MTL, textures, .bvh and .sk"""

    bl_idname = "zzavatar.prepare_finish"
    bl_label = "Finish Avatar"
    bl_options = {"REGISTER", "UNDO"}

    directory: bpy.props.StringProperty(name="Folder", subtype="DIR_PATH",
                                        description="Where the avatar's files are written")
    name: bpy.props.StringProperty(name="Name", description="The avatar's name (default: the mesh's)")

    @classmethod
    def poll(cls, context):
        return _fit_armature(context) is not None or cannot_run(cls, "the active object must be a fitted armature")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reports_errors
    def execute(self, context):
        from ..core.errors import ZZError
        from .prepare import FRAME_KEY, frame_of, joints_of, make_avatar, source_mesh, write_avatar
        from .cleanup import nothing_left_on_error
        if not self.directory:
            raise ZZError("choose a folder to write the avatar to")
        armature = _fit_armature(context)
        if armature.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        mesh = source_mesh(armature)
        name = self.name or mesh.name
        frame = frame_of(armature)
        joints = joints_of(armature)
        left_out = list(armature[FRAME_KEY]["left_out"])
        with nothing_left_on_error():
            rig, avatar, skeleton, method = make_avatar(context, mesh, joints, frame, left_out, name)
            obj_path = write_avatar(context, avatar, skeleton, Path(bpy.path.abspath(self.directory)), name)
        bpy.data.objects.remove(armature)
        mesh.hide_set(True)
        for o in context.view_layer.objects:
            o.select_set(False)
        rig.select_set(True)
        context.view_layer.objects.active = rig
        self.report({"INFO"}, f"Wrote {obj_path} and its .bvh and .sk; skin: {method}")
        return {"FINISHED"}


class ZZAVATAR_PT_prepare(bpy.types.Panel):
    """Prepare an avatar from a bare humanoid mesh."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ZZavatar"
    bl_label = "Prepare Avatar"
    bl_parent_id = "ZZAVATAR_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator(ZZAVATAR_OT_prepare_fit.bl_idname, icon="ARMATURE_DATA")
        col.operator(ZZAVATAR_OT_prepare_refit.bl_idname, icon="FILE_REFRESH")
        col.operator(ZZAVATAR_OT_prepare_finish.bl_idname, icon="CHECKMARK")


CLASSES = (ZZAVATAR_OT_prepare_fit, ZZAVATAR_OT_prepare_refit, ZZAVATAR_OT_prepare_finish, ZZAVATAR_PT_prepare)
