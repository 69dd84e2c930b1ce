"""The skeleton of a glTF, GLB or VRM file (nodes' rest transforms) and a VRM's own humanoid map, without Blender."""

import json
import struct
from pathlib import Path

import numpy as np

from .errors import ZZError
from .rig import Rig

GLB_MAGIC = b"glTF"


def read_gltf_json(path):
    """The JSON document of a .gltf, or of a .glb/.vrm binary."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ZZError(f"cannot read: {exc.strerror or exc}", path) from None
    if data[:4] == GLB_MAGIC:
        if len(data) < 20:
            raise ZZError("truncated glTF binary", path)
        length, kind = struct.unpack_from("<I4s", data, 12)
        if kind != b"JSON":
            raise ZZError("glTF binary without a JSON chunk first", path)
        data = data[20:20 + length]
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ZZError(f"not a glTF file ({exc})", path) from None


def _local(node):
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    t = np.array(node.get("translation", (0, 0, 0)), dtype=np.float64)
    x, y, z, w = node.get("rotation", (0, 0, 0, 1))
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * np.array(node.get("scale", (1, 1, 1)), dtype=np.float64)
    m[:3, 3] = t
    return m


def vrm_humanoid(doc):
    """{VRM humanoid bone name: node index} of a VRM 1.0 (VRMC_vrm) or 0.x (VRM) document, else {}."""
    ext = doc.get("extensions", {})
    if "VRMC_vrm" in ext:
        bones = ext["VRMC_vrm"].get("humanoid", {}).get("humanBones", {})
        return {k: v["node"] for k, v in bones.items() if isinstance(v, dict) and "node" in v}
    if "VRM" in ext:
        bones = ext["VRM"].get("humanoid", {}).get("humanBones", [])
        return {b["bone"]: b["node"] for b in bones if "bone" in b and b.get("node", -1) >= 0}
    return {}


def node_names(doc):
    """Each node's name as Blender's importer names it (unnamed nodes: node_<index>)."""
    return [n.get("name") or f"node_{i}" for i, n in enumerate(doc.get("nodes", []))]


def gltf_rig(path):
    """(rig of the skin joints, or of the VRM humanoid's nodes when nothing is skinned, in glTF's Y-up
    metres; {VRM humanoid bone: node name})."""
    doc = read_gltf_json(path)
    nodes = doc.get("nodes", [])
    names = node_names(doc)
    parent = [-1] * len(nodes)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            parent[c] = i
    world = [None] * len(nodes)

    def matrix(i):
        if world[i] is None:
            world[i] = _local(nodes[i]) if parent[i] < 0 else matrix(parent[i]) @ _local(nodes[i])
        return world[i]

    humanoid = vrm_humanoid(doc)
    joints = sorted({j for s in doc.get("skins", []) for j in s.get("joints", [])})
    if not joints and humanoid:
        # Nodes from the humanoid's lowest common root down to every humanoid node.
        keep = set()
        for i in humanoid.values():
            while i >= 0 and i not in keep:
                keep.add(i)
                i = parent[i]
        joints = sorted(keep)
    if not joints:
        raise ZZError("no skeleton in the file (no skin and no VRM humanoid)", path)
    keep = set(joints)
    order, stack = [], [j for j in joints if parent[j] not in keep][::-1]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend([c for c in nodes[i].get("children", []) if c in keep][::-1])
    slot = {j: k for k, j in enumerate(order)}
    heads = np.array([matrix(j)[:3, 3] for j in order])
    tails = heads.copy()
    for k, j in enumerate(order):
        kids = [c for c in nodes[j].get("children", []) if c in keep]
        if kids:
            tails[k] = np.mean([matrix(c)[:3, 3] for c in kids], axis=0)
        elif parent[j] in keep:
            tails[k] = heads[k] + 0.5 * (heads[k] - matrix(parent[j])[:3, 3])
        else:
            tails[k] = heads[k] + np.array([0.0, 0.05, 0.0])
    rig = Rig([names[j] for j in order], heads, tails, [slot.get(parent[j], -1) for j in order])
    return rig, {k: names[v] for k, v in humanoid.items() if 0 <= v < len(names)}
