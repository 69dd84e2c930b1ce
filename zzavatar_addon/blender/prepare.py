"""Prepare an avatar from a bare humanoid mesh: the fitted armature, skin weights, the report's files.

The pure fitter (prepare/) finds the joints in the mesh's own space; the avatar is then made in
the template's frame, as the avatar importer makes one: Blender's Z-up, metres, facing +Y (the
.sk's -Z), the feet on the floor, so the written OBJ (Y-up) and .sk/.bvh read back unchanged.
"""

import re
from pathlib import Path

import bmesh
import bpy
import numpy as np
from mathutils import Matrix

from ..core.bvh_format import write_bvh
from ..core.convert import sk_to_bvh
from ..core.errors import ZZError
from ..core.obj_check import check_obj
from ..core.rig import rig_from_skeleton
from ..core.sk_format import write_sk
from ..core.skeleton import JOINTS, TEMPLATE_PARENTS, Skeleton, z_up_to_y_up
from ..prepare.mesh import MAX_VERTICES, Mesh
from ..prepare.weights import nearest_bone_weights
from .armature import build_armature, read_rig
from .cleanup import nothing_left_on_error

CHECK_LIMIT = 40_000_000    # bytes: bigger OBJ files go to Blender's importer without our line check (a minute)
HEAT_LIMIT = 150_000        # vertices: above this, bone heat (minutes and gigabytes) is not tried
LEVELS = 100                # fallback weights are written in steps of 1/LEVELS
FRAME_KEY = "zzavatar_prepare"
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])


def mesh_of(obj):
    """An object's mesh in world space as the fitter takes it, triangles grouped by vertex group."""
    me = obj.data
    me.calc_loop_triangles()
    n = len(me.vertices)
    co = np.empty(n * 3)
    me.vertices.foreach_get("co", co)
    world = np.array(obj.matrix_world)
    co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    tris = np.empty(len(me.loop_triangles) * 3, np.int64)
    me.loop_triangles.foreach_get("vertices", tris)
    tris = tris.reshape(-1, 3)
    names = [""] + [g.name for g in obj.vertex_groups]
    group = np.zeros(n, np.int64)
    if obj.vertex_groups and n <= HEAT_LIMIT:
        for v in me.vertices:
            if len(v.groups):
                group[v.index] = v.groups[0].group + 1
    return Mesh(co, tris, group[tris[:, 0]] if len(tris) else None, names, obj.name)


def left_out_lines(left_out, shown=12):
    """The parts left out, largest first, the smallest summed up."""
    lines = [f"left out: {name} ({parts} part{'s' if parts > 1 else ''}, {count} vertices)"
             for name, parts, count in left_out[:shown]]
    rest = left_out[shown:]
    if rest:
        lines.append(f"left out: {sum(p for _, p, _ in rest)} more small parts ({sum(c for _, _, c in rest)} "
                     f"vertices: {', '.join(n for n, _, _ in rest[:4])}, ...)")
    return lines


def frame_of(armature):
    """The frame found for a fitted armature's mesh (kept on the armature by fitted_armature)."""
    from ..prepare.frame import Frame
    data = armature.get(FRAME_KEY)
    if data is None:
        raise ZZError(f"'{armature.name}' is not a fitted armature (use Fit Skeleton on a mesh first)")
    return Frame(np.array(data["rotation"]).reshape(3, 3), np.array(data["origin"]), data["height"],
                 data["unit"], data["unit_name"], [])


def template_skeleton(joints):
    """The 25-joint skeleton at these positions (Y-up, as a .sk holds it)."""
    return Skeleton(JOINTS, [TEMPLATE_PARENTS[n] for n in JOINTS], joints)


def fitted_armature(context, fit, mesh_obj):
    """An armature at the fitted joints in the mesh's world space, the frame found kept on it."""
    rig = rig_from_skeleton(template_skeleton(z_up_to_y_up(fit.joints)))
    armature = build_armature(context, f"{mesh_obj.name}_fit", rig, collection=mesh_obj.users_collection[0])
    f = fit.frame
    armature[FRAME_KEY] = {"mesh": mesh_obj.name, "rotation": f.rotation.ravel().tolist(),
                           "origin": f.origin.tolist(), "height": f.height, "unit": f.unit,
                           "unit_name": f.unit_name, "joints": fit.joints.ravel().tolist(),
                           "left_out": np.flatnonzero(~fit.skin.keep_verts).tolist()}
    return armature


def joints_of(armature):
    """The 25 joints of a fitted armature as it stands now (world space): each bone's tail, ROOT
    where WAIST and TORSO start."""
    rig = read_rig(armature)
    out = np.zeros((len(JOINTS), 3))
    for i, name in enumerate(JOINTS):
        if name == "ROOT":
            out[i] = rig.heads[rig.index["WAIST"]]
        elif name not in rig.index:
            raise ZZError(f"the fitted armature has lost its bone {name}")
        else:
            out[i] = rig.tails[rig.index[name]]
    return out


def to_template(frame):
    """4x4 matrix from the mesh's world space to the avatar's (template frame, Z-up, metres)."""
    m = np.eye(4)
    m[:3, :3] = Y_UP_TO_Z_UP @ frame.rotation * frame.unit
    m[:3, 3] = -m[:3, :3] @ frame.origin
    return m


def make_avatar(context, source, joints, frame, left_out, name, progress=None):
    """A skinned avatar from the source mesh object and its joints (world space): a new mesh in the
    template frame without the parts left out, a new armature; (armature, mesh, how it was skinned)."""
    say = progress or (lambda text: None)
    with nothing_left_on_error():
        data = source.data.copy()
        data.name = name
        mesh = bpy.data.objects.new(name, data)
        source.users_collection[0].objects.link(mesh)
        mesh.vertex_groups.clear()          # the file's own groups (MakeHuman's `body`, helpers)
        for mod in list(mesh.modifiers):
            mesh.modifiers.remove(mod)
        data.transform(source.matrix_world)
        if len(left_out):
            bm = bmesh.new()
            bm.from_mesh(data)
            bm.verts.ensure_lookup_table()
            bmesh.ops.delete(bm, geom=[bm.verts[i] for i in left_out], context="VERTS")
            bm.to_mesh(data)
            bm.free()
        matrix = to_template(frame)
        data.transform(Matrix(matrix.tolist()))
        body = (joints - frame.origin) @ frame.rotation.T * frame.unit
        skeleton = template_skeleton(body)
        armature = build_armature(context, f"{name}_rig", rig_from_skeleton(skeleton),
                                  collection=mesh.users_collection[0])
        say(f"skinning {len(data.vertices)} vertices")
        method = skin(context, mesh, armature, say)
    return armature, mesh, skeleton, method


def skin(context, mesh, armature, say=None):
    """Parent the mesh to the armature with weights: bone heat, else nearest bones; says which."""
    for o in context.view_layer.objects:
        o.select_set(False)
    mesh.select_set(True)
    armature.select_set(True)
    context.view_layer.objects.active = armature
    n = len(mesh.data.vertices)
    rig = read_rig(armature)
    if n > HEAT_LIMIT:
        bpy.ops.object.parent_set(type="ARMATURE_NAME")
        _write(mesh, rig.names, nearest_bone_weights(_coords(mesh), rig.heads, rig.tails, _tell(say)))
        return f"nearest-bone weights (bone heat is not tried above {HEAT_LIMIT} vertices)"
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    weights = read_weights(mesh, rig.names)
    empty = np.flatnonzero(weights.sum(1) <= 0)
    if len(empty) == 0:
        return "bone heat (ARMATURE_AUTO)"
    fill = nearest_bone_weights(_coords(mesh)[empty], rig.heads, rig.tails)
    _write(mesh, rig.names, fill, empty)
    if len(empty) == n:
        return "nearest-bone weights (bone heat weighting failed for every vertex)"
    return (f"bone heat (ARMATURE_AUTO), and nearest-bone weights for the {len(empty)} of {n} vertices "
            "it left without any")


def _tell(say):
    if say is None:
        return None
    return lambda done, total: say(f"weights {done}/{total} vertices")


def _coords(mesh):
    co = np.empty(len(mesh.data.vertices) * 3)
    mesh.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def read_weights(mesh, names):
    """(V, B) vertex weights of the groups named after the bones."""
    column = {g.index: names.index(g.name) for g in mesh.vertex_groups if g.name in names}
    out = np.zeros((len(mesh.data.vertices), len(names)))
    for v in mesh.data.vertices:
        for g in v.groups:
            k = column.get(g.group)
            if k is not None:
                out[v.index, k] = g.weight
    return out


def _write(mesh, names, weights, rows=None):
    """Weights (R, B) into the bone groups for the vertices `rows` (all by default), in 1/LEVELS steps."""
    rows = np.arange(len(weights)) if rows is None else np.asarray(rows)
    level = np.rint(weights * LEVELS).astype(np.int64)
    for b, name in enumerate(names):
        group = mesh.vertex_groups.get(name) or mesh.vertex_groups.new(name=name)
        for q in np.unique(level[:, b]):
            if q > 0:
                group.add(rows[level[:, b] == q].tolist(), q / LEVELS, "REPLACE")


def write_avatar(context, mesh, skeleton, folder, name):
    """The report's files: NAME.obj (one g group per joint, each face in its strongest bone's), its
    .mtl and textures, NAME.bvh and NAME.sk; returns the OBJ's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    obj_path = folder / f"{name}.obj"
    for o in context.view_layer.objects:
        o.select_set(False)
    mesh.select_set(True)
    context.view_layer.objects.active = mesh
    bpy.ops.wm.obj_export(
        filepath=str(obj_path), export_selected_objects=True, apply_modifiers=False,
        export_uv=True, export_normals=True, export_materials=True,
        export_triangulated_mesh=False, export_vertex_groups=True,
        export_object_groups=False, export_material_groups=False,
        export_smooth_groups=False, path_mode="COPY", forward_axis="NEGATIVE_Z", up_axis="Y")
    groups = {g.decode("utf-8", "replace").strip() for g in re.findall(rb"^g (.*)$", obj_path.read_bytes(), re.M)}
    stray = sorted(groups - set(JOINTS))
    if stray:
        raise ZZError(f"the OBJ written has groups that are no joints: {', '.join(stray[:5])}", obj_path)
    write_sk(skeleton, folder / f"{name}.sk", name=name)
    write_bvh(sk_to_bvh(skeleton), folder / f"{name}.bvh")
    return obj_path


IMPORTERS = {".obj": "obj", ".ply": "ply", ".stl": "stl", ".glb": "gltf", ".gltf": "gltf", ".fbx": "fbx",
             ".dae": "collada"}


def import_mesh(context, path):
    """Import a mesh file as one mesh object in the file's own axes (OBJ, PLY, STL: no axis change)."""
    path = Path(path)
    kind = IMPORTERS.get(path.suffix.lower())
    if kind is None:
        raise ZZError(f"not a mesh file this reads ({', '.join(sorted(IMPORTERS))})", path)
    if not path.is_file():
        raise ZZError("file not found", path)
    if kind == "obj":
        data = path.read_bytes()
        count = data.count(b"\nv ") + data.startswith(b"v ")
        if count > MAX_VERTICES:
            raise ZZError(f"{count} vertices: more than the {MAX_VERTICES} a mesh to prepare may have "
                          "(decimate it first)", path)
        del data
        if path.stat().st_size <= CHECK_LIMIT:
            check_obj(path)         # a bad line named (Blender's importer skips it silently)
    before = set(bpy.data.objects[:])
    if kind == "obj":
        result = bpy.ops.wm.obj_import(filepath=str(path), forward_axis="Y", up_axis="Z",
                                       import_vertex_groups=True)
    elif kind == "ply":
        result = bpy.ops.wm.ply_import(filepath=str(path), forward_axis="Y", up_axis="Z")
    elif kind == "stl":
        result = bpy.ops.wm.stl_import(filepath=str(path), forward_axis="Y", up_axis="Z")
    elif kind == "gltf":
        result = bpy.ops.import_scene.gltf(filepath=str(path))
    elif kind == "collada":
        if bpy.app.version >= (5, 0, 0):
            raise ZZError(f"this Blender ({bpy.app.version_string}) has no Collada importer (removed in 5.0)", path)
        result = bpy.ops.wm.collada_import(filepath=str(path))
    else:
        result = bpy.ops.import_scene.fbx(filepath=str(path))
    if "FINISHED" not in result:
        raise ZZError("Blender's importer refused the file", path)
    new = [o for o in bpy.data.objects if o not in before]
    shown = set(context.view_layer.objects[:])
    # (a glTF importer's bone shapes are meshes outside the view layer or hidden: not the body)
    meshes = [o for o in new if o.type == "MESH" and o in shown and o.visible_get()]
    for m in meshes:        # a rigged file: the bare mesh only, where it stands
        world = m.matrix_world.copy()
        m.parent = None
        m.matrix_world = world
        for mod in [mod for mod in m.modifiers if mod.type == "ARMATURE"]:
            m.modifiers.remove(mod)
    for o in new:
        if o not in meshes:
            bpy.data.objects.remove(o)
    context.view_layer.update()         # (iterating the view layer's objects before this crashes 4.2)
    if not meshes:
        raise ZZError("no mesh in the file", path)
    if len(meshes) > 1:
        for o in context.view_layer.objects:
            o.select_set(o in meshes)
        context.view_layer.objects.active = meshes[0]
        bpy.ops.object.join()
    mesh = meshes[0]
    if len(mesh.data.vertices) > MAX_VERTICES:
        raise ZZError(f"{len(mesh.data.vertices)} vertices: more than the {MAX_VERTICES} a mesh to prepare "
                      "may have (decimate it first)", path)
    mesh.data.transform(mesh.matrix_world)
    mesh.matrix_world.identity()
    mesh.name = path.stem
    return mesh


def prepare_file(context, path, folder, up="auto", facing="auto", progress=None, render_take=None):
    """Mesh file in, avatar files out (folder/NAME.obj, .mtl, textures, .bvh, .sk, and with a take the
    previews NAME_fit.png and NAME_wave.png); the report's lines."""
    from ..prepare.fit import fit_mesh
    say = progress or (lambda text: None)
    path = Path(path)
    with nothing_left_on_error():
        say("reading")
        source = import_mesh(context, path)
        if len(source.data.vertices) > 0:
            say(f"{len(source.data.vertices)} vertices")
        fit = fit_mesh(mesh_of(source), up, facing, say)
        left_out = np.flatnonzero(~fit.skin.keep_verts)
        armature, mesh, skeleton, method = make_avatar(context, source, fit.joints, fit.frame, left_out,
                                                       path.stem, say)
        say("writing")
        obj_path = write_avatar(context, mesh, skeleton, folder, path.stem)
        bpy.data.objects.remove(source)
        if render_take is not None:
            say("rendering the previews")
            render_previews(context, armature, mesh, folder, path.stem, render_take)
    lines = list(fit.notes) + [f"skin: {method}"]
    kept = int(fit.skin.keep_verts.sum())
    lines.append(f"kept {kept} of {len(fit.skin.keep_verts)} vertices (the largest connected skin)")
    lines += left_out_lines(fit.skin.left_out)
    report = Path(folder) / f"{path.stem}_prepare.txt"
    report.write_text("\n".join([f"prepared {path}"] + lines) + "\n", encoding="utf-8")
    return obj_path, armature, mesh, lines


def source_mesh(armature):
    """The mesh a fitted armature was fitted to."""
    name = armature[FRAME_KEY]["mesh"]
    mesh = bpy.data.objects.get(name)
    if mesh is None or mesh.type != "MESH":
        raise ZZError(f"the mesh '{name}' this armature was fitted to is gone")
    return mesh


def set_joints(context, armature, joints):
    """Move a fitted armature's bones to new joints (world space), in edit mode."""
    rig = rig_from_skeleton(template_skeleton(z_up_to_y_up(joints))).with_min_length()
    context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        inverse = np.linalg.inv(np.array(armature.matrix_world))
        for i, name in enumerate(rig.names):
            eb = armature.data.edit_bones[name]
            eb.head = (inverse[:3, :3] @ rig.heads[i] + inverse[:3, 3]).tolist()
            eb.tail = (inverse[:3, :3] @ rig.tails[i] + inverse[:3, 3]).tolist()
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")


WAVE_SECONDS = 1.8          # the sample take's right hand is up, mid-wave, here


def render_previews(context, armature, mesh, folder, name, take):
    """Two Workbench stills: NAME_fit.png (the skin see-through, the fitted bones inside it) and
    NAME_wave.png (the avatar driven by the take, mid-wave); returns their paths."""
    from .bake import bake_take
    from .preview import frame_camera, render_still, setup_workbench
    folder = Path(folder)
    scene = context.scene
    bones = _bone_tubes(context, armature, mesh.users_collection[0])
    shading = scene.display.shading
    try:
        setup_workbench(scene, (480, 640))
        frame_camera(context, [mesh])
        mesh.color = (0.75, 0.75, 0.75, 1.0)
        bones.color = (1.0, 0.15, 0.05, 1.0)
        shading.color_type = "OBJECT"
        shading.show_xray = True
        shading.xray_alpha = 0.3
        scene.render.image_settings.file_format = "PNG"
        fit = folder / f"{name}_fit.png"
        scene.render.filepath = str(fit.resolve())
        bpy.ops.render.render(write_still=True)
    finally:
        shading.show_xray = False
        bpy.data.objects.remove(bones)
    action = bake_take(armature, take, scene=scene, name=f"{name} wave")
    start = int(action.frame_range[0])
    scene.frame_set(start + int(round(WAVE_SECONDS * scene.render.fps)))
    wave = render_still(context, folder / f"{name}_wave.png", [mesh], resolution=(480, 640))
    return fit, wave


def _bone_tubes(context, armature, collection):
    """A mesh of thin tubes along the armature's rest bones (Workbench renders no armature)."""
    rig = read_rig(armature)
    points = np.vstack([rig.heads, rig.tails])
    n = len(rig.names)
    data = bpy.data.meshes.new("zzavatar_bones")
    data.from_pydata(points.tolist(), [(i, i + n) for i in range(n)], [])
    obj = bpy.data.objects.new("zzavatar_bones", data)
    collection.objects.link(obj)
    skin = obj.modifiers.new("Skin", "SKIN")
    size = float(np.ptp(points[:, 2]))
    for k, v in enumerate(data.skin_vertices[0].data):
        v.radius = (0.012 * size, 0.012 * size)
        v.use_root = k < n          # one root in every bone's piece, else the Skin modifier drops it
    return obj
