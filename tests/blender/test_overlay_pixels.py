"""The viewport overlays drawn for real, offscreen (Blender 5.x), and their pixels read back."""

import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

from zzavatar_addon.blender import overlay, runtime  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.blender.preview import frame_camera  # noqa: E402
from zzavatar_addon.core.skeleton import INDEX, TEMPLATE_PARENTS, y_up_to_z_up  # noqa: E402
from zzavatar_addon.motion.sample import INFERRED, NOT_TRACKED, TRACKED  # noqa: E402
from zzavatar_addon.sources.files import TakeSource  # noqa: E402
from zzavatar_addon.sources.kinect import KinectPoseSource  # noqa: E402
from zzavatar_addon.takes.format import TakeWriter, read_take  # noqa: E402

from ..conftest import SAMPLES, StepClock  # noqa: E402

_PROBLEM = overlay.gpu_problem()
needs_gpu = pytest.mark.skipif(_PROBLEM is not None, reason=f"cannot draw offscreen: {_PROBLEM}")

W, H = 640, 480
INFERRED_JOINTS = ("ELBOW_LEFT", "KNEE_RIGHT")
NOT_TRACKED_JOINT = "HEAD"
BONES = [(INDEX[p], INDEX[j]) for j, p in TEMPLATE_PARENTS.items() if p is not None]


@pytest.fixture
def known_pose(tmp_path):
    """The humanoid driven through the session by one sample of the sample take whose states
    we set: two joints inferred, the head not tracked; the camera framing it."""
    take = read_take(SAMPLES / "takes" / "sample_take.zztake")
    positions = take.positions[120]
    states = np.full(25, TRACKED, np.int8)
    states[[INDEX[n] for n in INFERRED_JOINTS]] = INFERRED
    states[INDEX[NOT_TRACKED_JOINT]] = NOT_TRACKED
    path = tmp_path / "known.zztake"
    with TakeWriter(path, "test") as writer:
        writer.append(timestamp=0.0, positions=positions, states=states)
    armature, mesh, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    clock = StepClock()
    rt = runtime.start(bpy.context, source=TakeSource(path, clock=clock, threaded=False))
    clock.now = 0.1
    runtime.tick(bpy.context)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = W, H, 100
    camera = frame_camera(bpy.context, [mesh])
    bpy.context.view_layer.update()
    yield rt, armature, camera, positions, states
    runtime.stop()


def _expected_pixels(armature, camera, positions):
    """Where each joint should land (x, y pixel coordinates, y up), found without the overlay's code."""
    world = y_up_to_z_up(positions)
    anchor = np.array(armature.matrix_world @ armature.data.bones["WAIST"].head_local)
    world = world - world[INDEX["ROOT"]] + anchor
    scene = bpy.context.scene
    return np.array([tuple(world_to_camera_view(scene, camera, Vector(p)))[:2] for p in world]) * (W, H)


def _draw(rt, camera):
    geometry = overlay.skeleton_geometry(rt)
    return overlay.render_offscreen(W, H, view_projection=overlay.camera_view_projection(camera, W, H),
                                    geometry=geometry)


def _at(pixels, xy):
    x, y = np.floor(xy).astype(int)
    return pixels[y, x]


def _is(colour, state):
    """The pixel shows the state's colour (alpha-weighted over the cleared, transparent buffer)."""
    rgb, alpha = colour[:3], colour[3]
    return alpha > 0.6 and np.abs(rgb / alpha - overlay.COLOURS[state][:3]).max() < 0.05


def _segment_distance(points, a, b):
    """Distance of each point (N, 2) to the segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _drawn_bones(states):
    return [(p, j, min(states[p], states[j])) for p, j in BONES if min(states[p], states[j]) != NOT_TRACKED]


@needs_gpu
def test_joints_green_where_tracked_yellow_where_inferred_not_drawn_when_not_tracked(known_pose):
    rt, armature, camera, positions, states = known_pose
    pixels = _draw(rt, camera)
    xy = _expected_pixels(armature, camera, positions)
    assert (xy >= 0).all() and (xy < (W, H)).all()
    drawn = np.flatnonzero(states != NOT_TRACKED)
    checked = 0
    for j in drawn:
        # A joint drawn later within a point's size of this one may cover it: only a joint of
        # the same colour may be that close.
        others = [k for k in drawn if k > j and states[k] != states[j]]
        if others and np.abs(xy[others] - xy[j]).max(axis=1).min() < overlay.JOINT_SIZE:
            continue
        assert _is(_at(pixels, xy[j]), states[j]), (list(INDEX)[j], _at(pixels, xy[j]))
        checked += 1
    assert checked >= 20
    head = xy[INDEX[NOT_TRACKED_JOINT]]
    near = max(_segment_distance(head[None], xy[p], xy[j])[0] for p, j, _ in _drawn_bones(states))
    assert near > overlay.JOINT_SIZE   # the pose leaves the head's pixel clear of every drawn bone
    assert _at(pixels, head)[3] == 0.0


@needs_gpu
def test_bones_are_lines_between_their_joints_and_nothing_else_is_drawn(known_pose):
    rt, armature, camera, positions, states = known_pose
    pixels = _draw(rt, camera)
    xy = _expected_pixels(armature, camera, positions)
    bones = _drawn_bones(states)
    assert len(bones) == 24 - 1   # the head's bone is not drawn
    checked = 0
    for p, j, state in bones:
        length = np.linalg.norm(xy[j] - xy[p])
        for t in np.arange(overlay.JOINT_SIZE, length - overlay.JOINT_SIZE, 4.0) / max(length, 1e-9):
            point = xy[p] + t * (xy[j] - xy[p])
            # skip where another bone or joint of another colour is within a line's width
            near_bone = any(_segment_distance(point[None], xy[a], xy[b])[0] < 2 * overlay.LINE_WIDTH
                            for a, b, s in bones if s != state)
            near_joint = any(np.abs(xy[k] - point).max() < overlay.JOINT_SIZE
                             for k in np.flatnonzero(states != NOT_TRACKED) if states[k] != state)
            if near_bone or near_joint:
                continue
            assert _is(_at(pixels, point), state), (list(INDEX)[p], list(INDEX)[j], t, _at(pixels, point))
            checked += 1
    assert checked >= 60, checked
    # Nothing where no bone or joint projects.
    y, x = np.mgrid[0:H, 0:W]
    centres = np.stack([x.ravel() + 0.5, y.ravel() + 0.5], axis=1)
    reach = np.full(len(centres), np.inf)
    for p, j, _ in bones:
        reach = np.minimum(reach, _segment_distance(centres, xy[p], xy[j]) - overlay.LINE_WIDTH / 2)
    for k in np.flatnonzero(states != NOT_TRACKED):
        reach = np.minimum(reach, np.abs(centres - xy[k]).max(axis=1) - overlay.JOINT_SIZE / 2)
    painted = pixels.reshape(-1, 4)[:, 3] > 0.0
    assert painted.sum() > 1500
    assert reach[painted].max() < 1.5, reach[painted].max()   # within 1.5 px of a bone or joint


@needs_gpu
def test_the_background_pass_shows_the_sensor_image():
    import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    scene = bpy.context.scene
    scene.zzavatar.background = "DEPTH"
    rt = runtime.start(bpy.context, source=KinectPoseSource(emulate=True))
    try:
        end = time.monotonic() + 10
        while bpy.data.images.get(overlay.SENSOR_IMAGE) is None and time.monotonic() < end:
            runtime.tick(bpy.context)
            time.sleep(0.02)
        image = overlay.background_image(scene)
        assert image is not None and image.name == overlay.SENSOR_IMAGE
        frame = np.empty(image.size[0] * image.size[1] * 4, np.float32)
        image.pixels.foreach_get(frame)     # what the source converted, as Blender holds it
        frame = frame.reshape(image.size[1], image.size[0], 4)
        pixels = overlay.render_offscreen(image.size[0] // 2, image.size[1] // 2, images=[image])
    finally:
        runtime.stop()
    assert rt.session.source.frame is not None
    # The image is sRGB: the GPU decodes each texel to linear, then the offscreen holds the
    # average of each 2x2 block (the sample point falls between them).
    linear = np.where(frame[..., :3] <= 0.04045, frame[..., :3] / 12.92, ((frame[..., :3] + 0.055) / 1.055) ** 2.4)
    expected = linear.reshape(frame.shape[0] // 2, 2, frame.shape[1] // 2, 2, 3).mean(axis=(1, 3))
    error = np.abs(pixels[..., :3] - expected)
    print(f"background pass vs the downscaled frame: mean {error.mean():.5f}, max {error.max():.5f}")
    assert expected.std() > 0.02                # the frame shows something (the wall and the sphere)
    assert error.mean() < 0.002 and error.max() < 0.02
    assert np.all(pixels[..., 3] > 0.99)


def test_no_draw_handler_is_left_after_stop_or_unregister(known_pose, addon):
    rt, *_ = known_pose
    scene = bpy.context.scene
    scene.zzavatar.debug_view = True
    scene.zzavatar.background = "DEPTH"
    overlay.sync(scene, rt)
    handles = [h for h in overlay._handles.values() if h is not None]
    assert len(handles) == 2
    runtime.stop()
    for handle in handles:   # Blender itself no longer holds them
        with pytest.raises(ValueError, match="already removed"):
            bpy.types.SpaceView3D.draw_handler_remove(handle, "WINDOW")
    runtime.start(bpy.context, source=TakeSource(SAMPLES / "takes" / "sample_take.zztake", threaded=False))
    overlay.sync(scene, runtime.current())
    handles = [h for h in overlay._handles.values() if h is not None]
    assert len(handles) == 2
    addon.unregister()
    try:
        for handle in handles:
            with pytest.raises(ValueError, match="already removed"):
                bpy.types.SpaceView3D.draw_handler_remove(handle, "WINDOW")
        assert runtime.current() is None and overlay.active_handles() == []
    finally:
        addon.register()


@needs_gpu
def test_the_viewport_callbacks_draw_what_the_offscreen_render_draws(known_pose):
    """The draw handlers call the same functions, with the 3D view region's matrix."""
    import gpu
    rt, armature, camera, positions, states = known_pose
    scene = bpy.context.scene
    scene.zzavatar.debug_view = True
    scene.zzavatar.background = "IMAGE"
    backdrop = bpy.data.images.new("backdrop", 4, 3)
    backdrop.pixels.foreach_set(np.random.default_rng(1).random(4 * 3 * 4).astype(np.float32))
    scene.zzavatar.background_image = backdrop
    overlay.sync(scene, rt)
    area = next(a for a in bpy.context.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    region_3d = area.spaces.active.region_3d
    region_3d.view_distance = 6.0       # the default view frames the avatar
    offscreen = gpu.types.GPUOffScreen(W, H, format="RGBA16F")
    try:
        with offscreen.bind(), bpy.context.temp_override(area=area, region=region):
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=(0.0, 0.0, 0.0, 0.0))
            overlay._viewport_background()
            overlay._viewport_skeleton()
            matrix = bpy.context.region_data.perspective_matrix.copy()
            got = np.array(framebuffer.read_color(0, 0, W, H, 4, 0, "FLOAT").to_list(), np.float32).reshape(H, W, 4)
    finally:
        offscreen.free()
    want = overlay.render_offscreen(W, H, images=[backdrop], view_projection=matrix,
                                    geometry=overlay.skeleton_geometry(rt))
    green = (np.abs(want[..., :3] - overlay.COLOURS[TRACKED][:3]).max(axis=2) < 0.02).sum()
    assert green > 200, green      # the skeleton is in view
    assert np.array_equal(got, want)
