"""Characters from glTF, GLB, VRM and FBX files through Blender's own importers, made ZZavatar avatars."""

import shutil
import tempfile
from pathlib import Path

import bpy

from ..core.errors import ZZError
from ..core.gltf_skeleton import gltf_rig
from ..core.skeleton import y_up_to_z_up
from ..core.rig import Rig
from .armature import build_armature
from .cleanup import nothing_left_on_error
from .rig_driver import make_rig_avatar, vrm_map_of

SUFFIXES = (".glb", ".gltf", ".vrm", ".fbx", ".dae")


def _run_importer(path):
    suffix = path.suffix.lower()
    if suffix == ".fbx":
        return bpy.ops.import_scene.fbx(filepath=str(path))
    if suffix == ".dae":
        if bpy.app.version >= (5, 0, 0):
            raise ZZError(f"this Blender ({bpy.app.version_string}) has no Collada importer (removed in 5.0)", path)
        return bpy.ops.wm.collada_import(filepath=str(path))
    if suffix == ".vrm":
        # Blender's glTF importer reads a VRM (a glTF binary) under a .glb name.
        with tempfile.TemporaryDirectory() as tmp:
            copy = Path(tmp) / (path.stem + ".glb")
            shutil.copyfile(path, copy)
            return bpy.ops.import_scene.gltf(filepath=str(copy))
    return bpy.ops.import_scene.gltf(filepath=str(path))


def _armature_from_nodes(context, path, new):
    """An armature for a VRM whose humanoid bones are plain nodes (nothing skinned); the node objects'
    children hang from its bones."""
    rig, _ = gltf_rig(path)
    rig = Rig(rig.names, y_up_to_z_up(rig.heads), y_up_to_z_up(rig.tails), rig.parents)
    collection = next(iter(new)).users_collection[0] if new else context.collection
    arm = build_armature(context, path.stem, rig, collection=collection)
    by_name = {o.name: o for o in new}
    for name in rig.names:
        node = by_name.get(name)
        if node is None:
            continue
        for child in list(node.children):
            if child.name in rig.index:
                continue
            world = child.matrix_world.copy()
            child.parent = arm
            child.parent_type = "BONE"
            child.parent_bone = name
            child.matrix_world = world
    for name in rig.names:
        if name in by_name and by_name[name].type == "EMPTY":
            bpy.data.objects.remove(by_name[name])
    arm.data.display_type = "OCTAHEDRAL"
    arm.show_in_front = False
    context.view_layer.update()
    return arm


def import_character(context, path):
    """Import a character file and make its armature an avatar; returns (armature, bone map)."""
    path = Path(path)
    if not path.is_file():
        raise ZZError("no such file", path)
    if path.suffix.lower() not in SUFFIXES:
        raise ZZError(f"not a character file: expected {', '.join(SUFFIXES)}", path)
    if context.view_layer.objects.active is not None and context.view_layer.objects.active.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    with nothing_left_on_error():
        before = set(bpy.data.objects[:])
        try:
            result = _run_importer(path)
        except RuntimeError as exc:
            raise ZZError(f"Blender's importer refused the file: {str(exc).strip().splitlines()[-1]}", path) from None
        if "FINISHED" not in result:
            raise ZZError("Blender's importer refused the file", path)
        new = [o for o in bpy.data.objects if o not in before]
        arms = [o for o in new if o.type == "ARMATURE"]
        vrm = vrm_map_of(path)
        if not arms and vrm:
            arms = [_armature_from_nodes(context, path, new)]
        if not arms:
            raise ZZError("the file holds no armature (not a rigged character)", path)
        arm = max(arms, key=lambda o: len(o.data.bones))
        try:
            bone_map = make_rig_avatar(arm, vrm=vrm)
        except ZZError as exc:
            raise ZZError(exc.message, path) from None
        arm.zzavatar.source_obj = str(path)
        for o in context.view_layer.objects:
            if o is not None:
                o.select_set(False)
        arm.select_set(True)
        context.view_layer.objects.active = arm
    return arm, bone_map
