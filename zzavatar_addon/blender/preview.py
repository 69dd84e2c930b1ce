"""Workbench previews: a camera framing the avatars, rendered to a picture."""

from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector


def frame_camera(context, objects, name="ZZavatar Camera", direction=(0.35, 1.0, 0.25), distance=1.6):
    """A camera (made once) looking at the objects' bounding box from `direction`, `distance`
    times the box's diagonal away."""
    points = np.array([tuple(o.matrix_world @ Vector(c)) for o in objects for c in o.bound_box])
    low, high = points.min(axis=0), points.max(axis=0)
    centre = Vector(((low + high) / 2).tolist())
    size = float(np.linalg.norm(high - low))
    cam = bpy.data.objects.get(name)
    if cam is None:
        cam = bpy.data.objects.new(name, bpy.data.cameras.new(name))
        context.scene.collection.objects.link(cam)
    cam.data.lens = 50
    d = Vector(direction).normalized()
    cam.location = centre + d * size * distance
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    context.scene.camera = cam
    return cam


def setup_workbench(scene, resolution=(640, 480), transparent=False):
    """Workbench with textures and a neutral studio light: fast and headless (transparent:
    no world behind the objects, alpha 0 there)."""
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "TEXTURE"
    scene.render.film_transparent = transparent


def render_still(context, path, objects, resolution=(640, 480), transparent=False):
    """Render one picture of the objects to `path` (PNG, RGBA when transparent)."""
    scene = context.scene
    setup_workbench(scene, resolution, transparent)
    scene.render.image_settings.color_mode = "RGBA" if transparent else "RGB"
    if objects:   # else the scene camera as it is
        frame_camera(context, objects)
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(Path(path).resolve())
    bpy.ops.render.render(write_still=True)
    return Path(path)
