"""Armatures from rigs and rigs from armatures."""

import bpy
import numpy as np

from ..core.rig import Rig


def build_armature(context, name, rig, collection=None):
    """A new armature object holding the rig, linked to the collection (the active one by default)."""
    rig = rig.with_min_length()
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    (collection or context.collection).objects.link(obj)
    previous = context.view_layer.objects.active
    previous_mode = previous.mode if previous is not None else "OBJECT"
    if previous is not None and previous_mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")  # edit bones exist only in edit mode
    try:
        bones = []
        for i, bone_name in enumerate(rig.names):
            eb = data.edit_bones.new(bone_name)
            eb.head, eb.tail = rig.heads[i], rig.tails[i]
            eb.roll = 0.0
            bones.append(eb)
        for i, p in enumerate(rig.parents):
            if p >= 0:
                bones[i].parent = bones[p]
                bones[i].use_connect = bool(np.allclose(rig.heads[i], rig.tails[p], atol=1e-7))
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    for pb in obj.pose.bones:
        pb.rotation_mode = "QUATERNION"
    data.display_type = "STICK"
    obj.show_in_front = True
    return obj


def read_rig(obj):
    """The rest rig of an armature object, in world space."""
    bones = obj.data.bones
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    count = len(bones)
    heads = np.empty(count * 3)
    tails = np.empty(count * 3)
    bones.foreach_get("head_local", heads)
    bones.foreach_get("tail_local", tails)
    world = np.array(obj.matrix_world)
    heads = heads.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    tails = tails.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    # Blender stores float32: keep the shortest decimals that give the same float32.
    heads, tails = (np.array([float(str(v)) for v in a.astype(np.float32).ravel()]).reshape(-1, 3)
                    for a in (heads, tails))
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    order = parent_first(parents)
    slot = {old: new for new, old in enumerate(order)}
    return Rig([names[i] for i in order], heads[order], tails[order],
               [-1 if parents[i] < 0 else slot[parents[i]] for i in order])


def parent_first(parents):
    """Bone indices with every parent before its children."""
    kids = [[] for _ in parents]
    for k, p in enumerate(parents):
        if p >= 0:
            kids[p].append(k)
    order, stack = [], [i for i, p in enumerate(parents) if p < 0][::-1]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(kids[i][::-1])
    return order
