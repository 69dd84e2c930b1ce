"""Make the bundled sample avatars with the report's own avatar workflow, in Blender.

    python scripts/make_sample_avatars.py [--out DIR] [--only humanoid|creature]

(with a Python that has the ``bpy`` module, 4.2 or newer), or
``blender -b --python scripts/make_sample_avatars.py -- [--out DIR]``.

For each avatar, in a fresh empty scene:

1. a skeleton with the template's 25 joints (Y-up, metres, Kinect camera axes; the
   humanoid is the template itself, the creature a forward-leaning T-Rex-like biped);
2. a mesh whose vertices are the joints (plus a few shape-only points: head top,
   snout, tail) and whose edges are the bones, a Skin modifier with per-vertex radii
   and a Subdivision modifier, both applied, the result triangulated;
3. an armature with one bone per non-root joint J, from its parent P (head) to J
   (tail); the root joint ROOT has no bone. The mesh is parented to it with
   automatic weights (``parent_set(type='ARMATURE_AUTO')``);
4. "Polygroups": every vertex keeps only its highest-weight group (weight 1), so
   every face belongs to exactly one group, named after the bone (the joint at the
   bone's tail): 24 groups, no ``(null)`` face;
5. a 256x256 texture: one coloured cell per group with a checker pattern, UVs by
   Smart UV Project scaled into each face's group cell; a material using it;
6. Blender's own OBJ exporter (rest pose, vertex groups as ``g`` lines, triangles,
   no normals, the armature not exported). The OBJ is Y-up (forward -Z, up Y), so
   its coordinates are the .sk's. The MTL's ``map_Kd`` is rewritten to ``.\\NAME.png``
   as in the report's Figure 3;
7. the .sk (``write_sk``) and the .bvh (``sk_to_bvh`` + ``write_bvh``).

Everything is deterministic: there is no randomness anywhere.
"""

import argparse
import colorsys
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import bpy  # noqa: E402  (first: the bpy module makes bmesh importable)
import bmesh  # noqa: E402
import numpy as np  # noqa: E402

from zzavatar_addon.core.bvh_format import write_bvh  # noqa: E402
from zzavatar_addon.core.convert import sk_to_bvh  # noqa: E402
from zzavatar_addon.core.sk_format import read_sk, write_sk  # noqa: E402
from zzavatar_addon.core.skeleton import (  # noqa: E402
    JOINTS, TEMPLATE_PARENTS, TEMPLATE_POSITIONS, Skeleton, template, y_up_to_z_up)

TEXTURE_SIZE = 256
GRID = 5                      # 5 x 5 cells of the texture, one per group (24 used)
CELL_MARGIN = 3               # pixels kept clear around a cell's UVs (no bleeding)
SUBDIVISION_LEVELS = 1


# ---------------------------------------------------------------------------------
# The two avatars. Positions are Y-up metres in Kinect camera axes (the avatar faces
# -Z, its left side at -X), as in the .sk. Radii are the Skin modifier's (x, y).

def _mirror(left):
    """Left-side joint data plus the mirrored right side."""
    out = dict(left)
    for name, value in left.items():
        if name.endswith("_LEFT"):
            twin = name[:-5] + "_RIGHT"
            if isinstance(value, tuple) and len(value) == 3:
                out[twin] = (-value[0], value[1], value[2])
            else:
                out[twin] = value
    return out


HUMANOID = {
    "name": "humanoid",
    "skeleton": template,
    "radii": _mirror({
        "ROOT": (0.135, 0.135), "WAIST": (0.14, 0.14), "TORSO": (0.15, 0.15),
        "NECK": (0.05, 0.05), "HEAD": (0.105, 0.105),
        "HIP_LEFT": (0.095, 0.095), "KNEE_LEFT": (0.06, 0.06),
        "ANKLE_LEFT": (0.045, 0.045), "FOOT_LEFT": (0.04, 0.04),
        "SHOULDER_LEFT": (0.06, 0.06), "ELBOW_LEFT": (0.045, 0.045),
        "WRIST_LEFT": (0.034, 0.034), "HAND_LEFT": (0.04, 0.04),
        "INDEX_LEFT": (0.014, 0.014), "THUMB_LEFT": (0.014, 0.014),
    }),
    # Shape-only skin points: (attached to, Y-up position, radius).
    "extras": [
        ("HEAD", (0.0, 1.975, -0.1), (0.09, 0.09)),
    ],
    "palette": (0.0, 1.0),   # base hue, hue spread over the groups
}


def creature_skeleton():
    """A forward-leaning T-Rex-like biped with the template's joints and hierarchy."""
    pos = _mirror({
        "ROOT": (0.0, 1.17, 0.12),
        "WAIST": (0.0, 1.08, 0.30),
        "TORSO": (0.0, 1.36, -0.45),
        "NECK": (0.0, 1.58, -0.72),
        "HEAD": (0.0, 1.72, -0.98),
        "HIP_LEFT": (-0.22, 0.98, 0.26),
        "KNEE_LEFT": (-0.27, 0.62, 0.02),
        "ANKLE_LEFT": (-0.27, 0.22, 0.34),
        "FOOT_LEFT": (-0.28, 0.03, 0.0),
        "SHOULDER_LEFT": (-0.17, 1.26, -0.58),
        "ELBOW_LEFT": (-0.21, 1.12, -0.66),
        "WRIST_LEFT": (-0.21, 1.05, -0.8),
        "HAND_LEFT": (-0.21, 1.03, -0.84),
        "INDEX_LEFT": (-0.21, 0.96, -0.9),
        "THUMB_LEFT": (-0.16, 0.98, -0.88),
    })
    return Skeleton(JOINTS, [TEMPLATE_PARENTS[n] for n in JOINTS], [pos[n] for n in JOINTS])


CREATURE = {
    "name": "creature",
    "skeleton": creature_skeleton,
    "radii": _mirror({
        "ROOT": (0.23, 0.23), "WAIST": (0.19, 0.19), "TORSO": (0.2, 0.2),
        "NECK": (0.13, 0.13), "HEAD": (0.21, 0.21),
        "HIP_LEFT": (0.15, 0.15), "KNEE_LEFT": (0.11, 0.11),
        "ANKLE_LEFT": (0.065, 0.065), "FOOT_LEFT": (0.06, 0.06),
        "SHOULDER_LEFT": (0.06, 0.06), "ELBOW_LEFT": (0.045, 0.045),
        "WRIST_LEFT": (0.035, 0.035), "HAND_LEFT": (0.035, 0.035),
        "INDEX_LEFT": (0.016, 0.016), "THUMB_LEFT": (0.016, 0.016),
    }),
    "extras": [
        ("HEAD", (0.0, 1.66, -1.34), (0.13, 0.13)),       # snout
        ("WAIST", (0.0, 1.04, 0.72), (0.14, 0.14)),       # tail
        (-1, (0.0, 0.95, 1.12), (0.08, 0.08)),
        (-1, (0.0, 0.86, 1.5), (0.025, 0.025)),
    ],
    "palette": (0.12, 0.4),
}

AVATARS = (HUMANOID, CREATURE)


# ---------------------------------------------------------------------------------

def _bones(skeleton):
    """(bone name, parent joint, joint) for every non-root joint, in joint order."""
    return [(name, skeleton.parent(name), name) for name in skeleton.names
            if skeleton.parent(name) is not None]


def _select_only(*objects, active=None):
    for ob in bpy.context.scene.objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    bpy.context.view_layer.objects.active = active or objects[-1]


def build_skin_mesh(spec, skeleton):
    """The body: a Skin + Subdivision modifier on the joints-and-bones mesh, applied."""
    z_up = y_up_to_z_up(skeleton.positions)
    verts = [tuple(p) for p in z_up]
    edges = [(skeleton.index[p], skeleton.index[j]) for _, p, j in _bones(skeleton)]
    radii = [spec["radii"][n] for n in skeleton.names]
    for attach, pos, radius in spec["extras"]:
        verts.append(tuple(y_up_to_z_up(pos)))
        radii.append(radius)
        a = len(verts) - 2 if attach == -1 else skeleton.index[attach]
        edges.append((a, len(verts) - 1))
    me = bpy.data.meshes.new(spec["name"] + "_skin")
    me.from_pydata(verts, edges, [])
    ob = bpy.data.objects.new(spec["name"] + "_skin", me)
    bpy.context.scene.collection.objects.link(ob)
    skin = ob.modifiers.new("Skin", 'SKIN')
    skin.use_smooth_shade = True
    skin.branch_smoothing = 0.0
    for i, (r, node) in enumerate(zip(radii, me.skin_vertices[0].data)):
        node.radius = r
        node.use_root = i == skeleton.root
    sub = ob.modifiers.new("Subdivision", 'SUBSURF')
    sub.levels = SUBDIVISION_LEVELS
    sub.render_levels = SUBDIVISION_LEVELS

    depsgraph = bpy.context.evaluated_depsgraph_get()
    body_mesh = bpy.data.meshes.new_from_object(ob.evaluated_get(depsgraph))
    bpy.data.objects.remove(ob)
    bpy.data.meshes.remove(me)
    bm = bmesh.new()
    bm.from_mesh(body_mesh)
    # The Skin modifier leaves a few loose vertices and edges, and sometimes a small hole,
    # where its branch-node hulls overlap: drop the former, fill the latter.
    bmesh.ops.delete(bm, geom=[e for e in bm.edges if not e.link_faces], context='EDGES')
    bmesh.ops.delete(bm, geom=[v for v in bm.verts if not v.link_faces], context='VERTS')
    holes = [e for e in bm.edges if len(e.link_faces) == 1]
    if holes:
        bmesh.ops.holes_fill(bm, edges=holes, sides=0)
    bmesh.ops.triangulate(bm, faces=bm.faces[:], quad_method='BEAUTY', ngon_method='BEAUTY')
    open_edges = sum(len(e.link_faces) != 2 for e in bm.edges)
    if open_edges:
        raise RuntimeError(f"{spec['name']}: the body is not closed ({open_edges} open edges)")
    bm.to_mesh(body_mesh)
    bm.free()
    body_mesh.name = spec["name"]
    for poly in body_mesh.polygons:
        poly.use_smooth = True
    body = bpy.data.objects.new(spec["name"], body_mesh)
    bpy.context.scene.collection.objects.link(body)
    return body


def build_armature(spec, skeleton):
    """One bone per non-root joint J: head at its parent P, tail at J."""
    z_up = y_up_to_z_up(skeleton.positions)
    arm = bpy.data.armatures.new(spec["name"] + "_armature")
    rig = bpy.data.objects.new(spec["name"] + "_armature", arm)
    bpy.context.scene.collection.objects.link(rig)
    _select_only(rig)
    bpy.ops.object.mode_set(mode='EDIT')
    edit = {}
    for bone, parent, joint in _bones(skeleton):
        eb = arm.edit_bones.new(bone)
        eb.head = tuple(z_up[skeleton.index[parent]])
        eb.tail = tuple(z_up[skeleton.index[joint]])
        edit[bone] = eb
    for bone, parent, _ in _bones(skeleton):
        if parent in edit:
            edit[bone].parent = edit[parent]
    bpy.ops.object.mode_set(mode='OBJECT')
    return rig


def _segment_distances(points, heads, tails):
    """Distance from each point to each bone segment, (points, bones)."""
    d = tails - heads
    t = np.einsum("pbk,bk->pb", points[:, None, :] - heads[None], d) / np.maximum(
        np.einsum("bk,bk->b", d, d), 1e-12)
    t = np.clip(t, 0.0, 1.0)
    nearest = heads[None] + t[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=-1)


def polygroups(body, rig, skeleton):
    """Automatic weights, then one group per vertex: the one with the highest weight."""
    _select_only(body, rig, active=rig)
    bpy.ops.object.parent_set(type='ARMATURE_AUTO')
    me = body.data
    names = [b for b, _, _ in _bones(skeleton)]
    column = {vg.index: names.index(vg.name) for vg in body.vertex_groups if vg.name in names}
    weights = np.zeros((len(me.vertices), len(names)))
    for v in me.vertices:
        for g in v.groups:
            if g.group in column:
                weights[v.index, column[g.group]] = g.weight
    best = weights.argmax(axis=1)
    unweighted = np.flatnonzero(weights.max(axis=1) <= 0.0)
    if len(unweighted):      # heat weighting left some vertices out: nearest bone wins
        z_up = y_up_to_z_up(skeleton.positions)
        heads = np.array([z_up[skeleton.index[p]] for _, p, _ in _bones(skeleton)])
        tails = np.array([z_up[skeleton.index[j]] for _, _, j in _bones(skeleton)])
        co = np.array([me.vertices[i].co[:] for i in unweighted])
        best[unweighted] = _segment_distances(co, heads, tails).argmin(axis=1)
    for vg in list(body.vertex_groups):
        body.vertex_groups.remove(vg)
    for k, name in enumerate(names):
        members = np.flatnonzero(best == k).tolist()
        if not members:
            raise RuntimeError(f"{body.name}: no vertex has group {name} as its strongest")
        body.vertex_groups.new(name=name).add(members, 1.0, 'REPLACE')
    # The face's group as the OBJ exporter picks it (largest summed weight).
    face_group = np.array([np.bincount(best[list(p.vertices)], minlength=len(names)).argmax()
                           for p in me.polygons])
    return names, best, face_group, len(unweighted)


def make_texture(spec, names, path):
    """A GRID x GRID palette, one cell per group, with a checker pattern in each cell."""
    n = TEXTURE_SIZE
    cell = n // GRID
    img = np.zeros((n, n, 4), dtype=np.float32)
    img[..., 3] = 1.0
    img[..., :3] = 0.5
    yy, xx = np.mgrid[0:n, 0:n]
    checker = ((xx // 6 + yy // 6) % 2).astype(np.float32)
    base, spread = spec["palette"]
    for k, name in enumerate(names):
        row, col = divmod(k, GRID)
        hue = (base + spread * ((k * 0.618034) % 1.0)) % 1.0
        rgb = np.array(colorsys.hsv_to_rgb(hue, 0.55, 0.9), dtype=np.float32)
        y0, x0 = row * cell, col * cell
        block = checker[y0:y0 + cell, x0:x0 + cell, None]
        img[y0:y0 + cell, x0:x0 + cell, :3] = rgb * (0.82 + 0.18 * block)
    image = bpy.data.images.new(path.stem, n, n, alpha=False)
    image.pixels.foreach_set(img.ravel())
    image.filepath_raw = str(path)
    image.file_format = 'PNG'
    image.save()
    return image


def uv_unwrap(body, face_group):
    """Smart UV Project, then each face's UVs scaled into its group's texture cell."""
    _select_only(body)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    bpy.ops.uv.smart_project(angle_limit=math.radians(66.0), island_margin=0.02)
    bpy.ops.object.mode_set(mode='OBJECT')
    me = body.data
    uv = np.zeros(len(me.loops) * 2)
    me.uv_layers.active.data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 2)
    loop_face = np.zeros(len(me.loops), dtype=np.int64)
    for p in me.polygons:
        loop_face[p.loop_start:p.loop_start + p.loop_total] = p.index
    group = face_group[loop_face]
    row, col = np.divmod(group, GRID)
    cell = 1.0 / GRID
    margin = CELL_MARGIN / TEXTURE_SIZE
    origin = np.stack([col * cell + margin, row * cell + margin], axis=1)
    uv = origin + uv * (cell - 2 * margin)
    me.uv_layers.active.data.foreach_set("uv", uv.ravel())


def make_material(spec, image):
    mat = bpy.data.materials.new(spec["name"])
    if mat.node_tree is None:    # Blender 4.x; 5.x gives every material a node tree
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = next(n for n in nodes if n.type == 'BSDF_PRINCIPLED')
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.8
    return mat


def read_obj_groups(path):
    """Faces per `g` group of an OBJ (None for faces before any `g` line)."""
    counts, current = {}, None
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("g "):
            current = line[2:].strip()
        elif line.startswith("f "):
            counts[current] = counts.get(current, 0) + 1
    return counts


def export(spec, body, out):
    """Blender's OBJ exporter; then the MTL's map_Kd as a backslash relative path."""
    obj_path = out / f"{spec['name']}.obj"
    _select_only(body)
    bpy.ops.wm.obj_export(
        filepath=str(obj_path), export_selected_objects=True, apply_modifiers=False,
        export_uv=True, export_normals=False, export_materials=True,
        export_triangulated_mesh=True, export_vertex_groups=True,
        export_object_groups=False, export_material_groups=False,
        export_smooth_groups=False, path_mode='RELATIVE',
        forward_axis='NEGATIVE_Z', up_axis='Y')
    mtl_path = out / f"{spec['name']}.mtl"
    lines = mtl_path.read_text(encoding="utf-8").splitlines()
    png = f"{spec['name']}.png"
    lines = [f"map_Kd .\\{png}" if line.strip().startswith("map_Kd") else line for line in lines]
    if not any(line.startswith("map_Kd") for line in lines):
        raise RuntimeError(f"{mtl_path}: the exporter wrote no map_Kd line")
    mtl_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return obj_path, mtl_path


def make_avatar(spec, root):
    """Make one avatar's OBJ, MTL, PNG, .sk and .bvh under root/NAME/."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    out = root / spec["name"]
    out.mkdir(parents=True, exist_ok=True)
    skeleton = spec["skeleton"]()
    body = build_skin_mesh(spec, skeleton)
    rig = build_armature(spec, skeleton)
    names, best, face_group, unweighted = polygroups(body, rig, skeleton)
    image = make_texture(spec, names, out / f"{spec['name']}.png")
    uv_unwrap(body, face_group)
    body.data.materials.append(make_material(spec, image))
    obj_path, mtl_path = export(spec, body, out)

    groups = read_obj_groups(obj_path)
    bad = sorted(str(g) for g in groups if g not in names)
    missing = sorted(set(names) - set(groups))
    if bad or missing:
        raise RuntimeError(f"{obj_path}: faces outside the joint groups {bad}, "
                           f"groups with no face {missing}")

    sk_path = out / f"{spec['name']}.sk"
    write_sk(skeleton, sk_path, name=spec["name"])
    if read_sk(sk_path) != skeleton:
        raise RuntimeError(f"{sk_path}: does not read back as written")
    bvh_path = out / f"{spec['name']}.bvh"
    write_bvh(sk_to_bvh(skeleton), bvh_path)

    tris = len(body.data.polygons)
    print(f"{spec['name']}: {len(body.data.vertices)} vertices, {tris} triangles, "
          f"{len(groups)} groups (faces per group {min(groups.values())}..{max(groups.values())})"
          f", {unweighted} vertices without automatic weight")
    for path in (obj_path, mtl_path, out / f"{spec['name']}.png", sk_path, bvh_path):
        print(f"  wrote {path} ({path.stat().st_size} bytes)")


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=REPO / "sample_assets",
                        help="output folder (default: sample_assets/)")
    parser.add_argument("--only", choices=[a["name"] for a in AVATARS], action="append",
                        help="make only this avatar (repeatable)")
    args = parser.parse_args(argv)
    for spec in AVATARS:
        if not args.only or spec["name"] in args.only:
            make_avatar(spec, args.out.resolve())
    return 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    if bpy.app.background and "--" not in sys.argv and Path(sys.argv[0]).name.startswith("blender"):
        argv = []
    raise SystemExit(main(argv))
