"""Viewport overlays: the sensor's skeleton (debug view) and an image behind the avatar.

The overlay draws what the running session (blender/runtime.py) hands it through `sync`;
it never asks for the session itself. The viewport's draw callbacks and `render_offscreen`
(the demo's picture, the pixel tests) call the same drawing functions.
"""

import bpy
import gpu
import numpy as np
from gpu_extras.batch import batch_for_shader
from mathutils import Matrix

from ..core.skeleton import INDEX, TEMPLATE_PARENTS, y_up_to_z_up
from ..motion.sample import INFERRED, NOT_TRACKED, TRACKED

SENSOR_IMAGE = "ZZavatar Sensor"
_handles = {}
_shown = {"runtime": None}     # the running session's Runtime the skeleton is drawn from
_BONES = [(INDEX[j], INDEX[p]) for j, p in TEMPLATE_PARENTS.items() if p is not None]
COLOURS = {TRACKED: (0.1, 0.9, 0.2, 1.0), INFERRED: (1.0, 0.8, 0.1, 1.0)}   # by state
LINE_WIDTH = 3.0   # pixels
JOINT_SIZE = 7.0   # pixels
MAX_DEFER = 2      # ticks a new sensor image may wait for one that poses no avatar


def skeleton_geometry(runtime):
    """(bone line vertices, their colours, joint points, their colours) in Blender world space,
    of each driven avatar's last sample: a bone takes the lesser state of its two joints, a
    joint not tracked is not drawn, nor are its bones."""
    lines, line_colours, points, point_colours = [], [], [], []
    for avatar in runtime.session.avatars:
        sample = avatar.sample
        driver = runtime.drivers.get(avatar.name)
        if sample is None or driver is None or bpy.data.objects.get(avatar.name) is not driver.obj:
            continue
        world = y_up_to_z_up(sample.positions)
        # Drawn where the avatar stands: the sensor's ROOT put on the avatar's ROOT.
        anchor = np.array(driver.obj.matrix_world @ driver.obj.data.bones["WAIST"].head_local
                          if "WAIST" in driver.obj.data.bones else driver.obj.matrix_world.translation)
        world = world - world[INDEX["ROOT"]] + anchor
        states = sample.states.astype(int)
        for j, p in _BONES:
            state = min(states[j], states[p])
            if state != NOT_TRACKED:
                lines += [tuple(world[p]), tuple(world[j])]
                line_colours += [COLOURS[state]] * 2
        for j in np.flatnonzero(states != NOT_TRACKED):
            points.append(tuple(world[j]))
            point_colours.append(COLOURS[states[j]])
    return lines, line_colours, points, point_colours


def draw_skeleton(view_projection, geometry):
    """Draw skeleton_geometry's bones and joints seen through `view_projection` (a 4x4
    mathutils Matrix: the region's in the viewport, the camera's offscreen)."""
    lines, line_colours, points, point_colours = geometry
    width, height = gpu.state.viewport_get()[2:]
    with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
        gpu.matrix.load_identity()
        gpu.matrix.load_projection_matrix(view_projection)
        gpu.state.depth_test_set("NONE")
        gpu.state.blend_set("ALPHA")
        if lines:
            # A polyline shader: wide GL lines are not drawn by every GPU backend.
            shader = gpu.shader.from_builtin("POLYLINE_FLAT_COLOR")
            batch = batch_for_shader(shader, "LINES", {"pos": lines, "color": line_colours})
            shader.uniform_float("viewportSize", (width, height))
            shader.uniform_float("lineWidth", LINE_WIDTH)
            batch.draw(shader)
        if points:
            shader = _point_shader()
            batch = batch_for_shader(shader, "POINTS", {"pos": points, "color": point_colours})
            batch.draw(shader)
            gpu.state.program_point_size_set(False)
        gpu.state.blend_set("NONE")


def _point_shader():
    """The joints' shader, its point size set (POINT_FLAT_COLOR where Blender has it)."""
    try:
        shader = gpu.shader.from_builtin("POINT_FLAT_COLOR")
    except ValueError:   # an older Blender: the point size is GL state
        gpu.state.point_size_set(JOINT_SIZE)
        return gpu.shader.from_builtin("FLAT_COLOR")
    gpu.state.program_point_size_set(True)
    shader.uniform_float("size", JOINT_SIZE)
    return shader


def draw_image(image):
    """Draw a Blender image stretched over the whole viewport (alpha blended); False when the
    image has no pixels to draw (a missing file)."""
    try:
        texture = gpu.texture.from_image(image)
    except Exception:  # Blender raises a bare RuntimeError/SystemError for an image without pixels
        return False
    if hasattr(texture, "anisotropic_filter"):   # Blender 5.x
        # No use on a quad facing the screen, and llvmpipe (software GL) blurs the image with it.
        texture.anisotropic_filter(False)
    shader = gpu.shader.from_builtin("IMAGE")
    batch = batch_for_shader(shader, "TRI_STRIP", {"pos": ((-1, -1), (1, -1), (-1, 1), (1, 1)),
                                                   "texCoord": ((0, 0), (1, 0), (0, 1), (1, 1))})
    with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
        gpu.matrix.load_identity()
        gpu.matrix.load_projection_matrix(Matrix.Identity(4))
        gpu.state.depth_mask_set(False)
        gpu.state.blend_set("ALPHA")
        shader.uniform_sampler("image", texture)
        batch.draw(shader)
        gpu.state.blend_set("NONE")
        gpu.state.depth_mask_set(True)
    return True


def background_image(scene):
    """The image the scene's background setting shows, or None."""
    settings = scene.zzavatar
    if settings.background == "NONE":
        return None
    if settings.background in ("SENSOR", "DEPTH"):
        return bpy.data.images.get(SENSOR_IMAGE)
    return settings.background_image


def _viewport_skeleton():
    """POST_VIEW callback: the sensor's skeleton through the region's view."""
    runtime = _shown["runtime"]
    if runtime is not None:
        draw_skeleton(bpy.context.region_data.perspective_matrix, skeleton_geometry(runtime))


def _viewport_background():
    """PRE_VIEW callback: the chosen image over the whole viewport, behind the scene."""
    image = background_image(bpy.context.scene)
    if image is not None:
        draw_image(image)


def gpu_problem():
    """Why this Blender cannot draw offscreen (one line), or None when it can."""
    init = getattr(gpu, "init", None)
    if bpy.app.background and init is None:
        return (f"Blender {bpy.app.version_string}'s bpy module has no GPU in background mode "
                "(Blender 5.x's has, after gpu.init())")
    try:
        if bpy.app.background:
            init()
        gpu.types.GPUOffScreen(4, 4).free()
    except Exception as exc:  # no GPU context: Blender raises SystemError or RuntimeError
        return f"Blender {bpy.app.version_string} cannot draw offscreen here: {exc}"
    return None


def camera_view_projection(camera, width, height):
    """The scene camera's view-projection matrix for a width x height picture."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return camera.calc_matrix_camera(depsgraph, x=width, y=height) @ camera.matrix_world.inverted()


def render_offscreen(width, height, images=(), view_projection=None, geometry=None):
    """Draw images (each over the whole picture, in order) then the skeleton, with the
    viewport's drawing functions, into an offscreen buffer; returns its pixels, float RGBA
    (height, width, 4) in linear colour, rows bottom-up. Call gpu_problem() first."""
    offscreen = gpu.types.GPUOffScreen(width, height, format="RGBA16F")
    try:
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0))
            for image in images:
                draw_image(image)
            if geometry is not None:
                draw_skeleton(view_projection, geometry)
            pixels = framebuffer.read_color(0, 0, width, height, 4, 0, "FLOAT")
    finally:
        offscreen.free()
    return np.array(pixels.to_list(), np.float32).reshape(height, width, 4)


def update_sensor_image(runtime, busy=False):
    """Copy the source's newest colour or depth image into the sensor image, in one
    foreach_set, only when the sensor delivered a new one (the source's worker converted it,
    into buffers it reuses). busy: this tick already posed avatars, so the copy waits for the
    next tick (at most MAX_DEFER ticks): a 30 fps sensor's frames and skeletons then land in
    alternate ticks of the 60 Hz timer, not both in one."""
    if _handles.get("background") is None:
        return
    if busy and _shown.get("deferred", 0) < MAX_DEFER:
        _shown["deferred"] = _shown.get("deferred", 0) + 1
        return
    _shown["deferred"] = 0
    source = runtime.session.source
    scene = bpy.data.scenes.get(runtime.scene_name)
    kind = "depth" if scene is not None and scene.zzavatar.background == "DEPTH" else "color"
    got = source.sensor_image(kind, _shown.get("image_serial"))
    if got is None:
        return
    serial, rgba = got
    height, width = rgba.shape[:2]
    image = bpy.data.images.get(SENSOR_IMAGE)
    if image is None or tuple(image.size) != (width, height):
        if image is not None:
            bpy.data.images.remove(image)
        image = bpy.data.images.new(SENSOR_IMAGE, width, height)
    image.pixels.foreach_set(rgba.ravel())
    image.update()
    _shown["image_serial"] = serial
    _shown["uploads"] = _shown.get("uploads", 0) + 1


def sync(scene, runtime, redraw=True):
    """Add or remove the draw callbacks to match the scene's settings and the running session (or None)."""
    settings = scene.zzavatar
    _shown["runtime"] = runtime
    _set("skeleton", settings.debug_view and runtime is not None, _viewport_skeleton, "POST_VIEW")
    _set("background", settings.background != "NONE", _viewport_background, "PRE_VIEW")
    if redraw:
        _redraw()


def _set(key, wanted, callback, kind):
    handle = _handles.get(key)
    if wanted and handle is None:
        _handles[key] = bpy.types.SpaceView3D.draw_handler_add(callback, (), "WINDOW", kind)
    elif not wanted and handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(handle, "WINDOW")
        _handles[key] = None


def active_handles():
    """Names of the draw callbacks installed now."""
    return sorted(k for k, h in _handles.items() if h is not None)


def remove_all():
    """Remove every draw callback and the sensor image."""
    for key in list(_handles):
        _set(key, False, None, None)
    _shown["runtime"] = None
    image = bpy.data.images.get(SENSOR_IMAGE)
    if image is not None:
        bpy.data.images.remove(image)
    _redraw()


def _redraw():
    wm = bpy.context.window_manager
    for window in getattr(wm, "windows", []):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
