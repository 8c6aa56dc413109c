"""The observation: the recorded camera, and the silhouettes behind the walker.

With a calibrated result the camera is the recorded one, frame by frame
(:func:`axes.blender_cameras`), at the result's image size. The silhouettes
(``silhouettes/NNNNN.png``, result frame ``f`` at Blender frame ``f + 1``) are
one image-sequence data-block, shown as the camera's background image
(viewport only) and/or on a plane that fills the camera's view beyond the
walker (rendered too), so scrubbing compares the estimate with the image.
An uncalibrated result of known footage gets its fitted static camera, the
footage (a movie clip, or the image folder as a sequence) as the camera's
background, frame for frame, and its silhouettes on a plane where they lie in
the footage; an older uncalibrated result gets a camera that circles the
walker at the estimated view angle, its silhouettes only the camera's
background.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from .animation import Keyer
from .axes import SENSOR_WIDTH_MM, blender_cameras, continuous_quaternions, look_at_matrix, to_blender
from .results import Result
from .sticks import emission_material

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")  # as the tracker reads
VIRTUAL_DISTANCE_M = 5.0
VIRTUAL_HEIGHT_M = 1.2
PLANE_BEYOND_M = 2.5  # the silhouette plane is this far beyond the walker's farthest hip depth


def _varies(values: np.ndarray) -> bool:
    return bool(np.ptp(values, axis=0).max() > 1e-9) if len(values) > 1 else False


def _image_size(result: Result) -> tuple[int, int]:
    if result.placed:  # the footage's
        w, h = (int(v) for v in result.meta["source"]["size"])
        return w, h
    if "image_size" in result.arrays:
        w, h = (int(v) for v in result.arrays["image_size"])
        return w, h
    if result.silhouettes:
        img = bpy.data.images.load(str(result.silhouettes[0]), check_existing=False)
        try:
            return int(img.size[0]), int(img.size[1])
        finally:
            bpy.data.images.remove(img)
    return 640, 480


def add_camera(context, result: Result, estimate, name: str):
    """The recorded camera (or the virtual one), made the scene camera, at the image size."""
    scene = context.scene
    n = result.n_frames
    width, height = _image_size(result)
    if result.calibrated or result.placed:
        a = result.arrays
        K, R, t = (a[k] for k in (("K", "R", "t") if result.calibrated else ("fit_K", "fit_R", "fit_t")))
        if not result.calibrated:  # one static camera
            K, R, t = (np.repeat(a[None], n, axis=0) for a in (K, R, t))
        cams = blender_cameras(K, R, t, (width, height))
        matrices, lens, shift = cams.matrix_world, cams.lens, np.column_stack([cams.shift_x, cams.shift_y])
        hips = to_blender(a["hip3d"] if result.calibrated else a["fit_hip3d"])
    else:
        view = np.radians(result.arrays["view_deg"])
        hips = to_blender(result.world_joints()[:, 0]) + np.array(estimate.location)
        eye = hips + VIRTUAL_DISTANCE_M * np.column_stack([np.sin(view), -np.cos(view), np.zeros(n)])
        eye[:, 2] = VIRTUAL_HEIGHT_M
        matrices = np.array([look_at_matrix(e, h) for e, h in zip(eye, hips)])
        lens, shift = np.full(n, 50.0), np.zeros((n, 2))
    data = bpy.data.cameras.new(name)
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = SENSOR_WIDTH_MM
    data.lens = float(lens[0])
    data.shift_x, data.shift_y = (float(v) for v in shift[0])
    cam = bpy.data.objects.new(name, data)
    context.collection.objects.link(cam)
    cam.rotation_mode = "QUATERNION"
    cam.matrix_world = Matrix(matrices[0].tolist())
    frames = np.arange(1, n + 1, dtype=float)
    if _varies(matrices.reshape(n, -1)):
        quats = continuous_quaternions(np.array([tuple(Matrix(m[:3, :3].tolist()).to_quaternion())
                                                 for m in matrices]))
        keyer = Keyer(cam, name=name)
        keyer.key("location", frames, matrices[:, :3, 3], group="Object Transforms")
        keyer.key("rotation_quaternion", frames, quats, group="Object Transforms")
    if _varies(np.column_stack([lens, shift])):
        keyer = Keyer(data, name=f"{name} lens")
        keyer.key("lens", frames, lens)
        keyer.key("shift_x", frames, shift[:, 0])
        keyer.key("shift_y", frames, shift[:, 1])
    depth = np.einsum("fi,fi->f", hips - matrices[:, :3, 3], -matrices[:, :3, 2])
    cam["dg_plane_distance"] = float(np.nanmax(depth) + PLANE_BEYOND_M)
    data.clip_start = 0.05
    data.clip_end = float(cam["dg_plane_distance"] * 2 + 10.0)
    cam["dg_image_size"] = (width, height)
    cam["dg_role"] = "camera"
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return cam


def beyond_everyone(camera, results: list[Result]) -> None:
    """For several people through one static camera: the silhouette planes beyond the farthest."""
    m = np.array(camera.matrix_world)
    depth = max(float(np.nanmax((to_blender(r.arrays["fit_hip3d"]) - m[:3, 3]) @ -m[:3, 2])) for r in results)
    camera["dg_plane_distance"] = depth + PLANE_BEYOND_M
    camera.data.clip_end = float(camera["dg_plane_distance"] * 2 + 10.0)


def _sequence_user(user, n_frames: int, start: int = 0) -> None:
    """Frame ``f + 1 + start`` shows ``NNNNN.png`` number ``f``."""
    user.frame_start = 1 + start
    user.frame_offset = -1
    user.frame_duration = n_frames
    user.use_auto_refresh = True
    user.use_cyclic = False


def silhouette_image(result: Result, name: str):
    img = bpy.data.images.load(str(result.silhouettes[0]), check_existing=False)
    img.name = name
    img.source = "SEQUENCE"
    return img


def add_footage_background(camera, result: Result, first: int) -> None:
    """The footage behind the camera view, frame for frame: Blender frame ``s`` shows footage frame
    ``first + s - 1`` (a result's frames are consecutive footage frames)."""
    data = camera.data
    data.show_background_images = True
    bg = data.background_images.new()
    if result.footage_kind == "video":
        clip = bpy.data.movieclips.load(str(result.footage), check_existing=True)
        clip.frame_start = 1  # Blender frame s shows video frame s - frame_start + frame_offset
        clip.frame_offset = first
        bg.source = "MOVIE_CLIP"
        bg.clip = clip
        bg.clip_user.use_render_undistorted = False
    else:
        files = sorted(f for f in result.footage.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        img = bpy.data.images.load(str(files[first]), check_existing=False)
        img.source = "SEQUENCE"
        bg.image = img
        _sequence_user(bg.image_user, len(files))
        bg.image_user.frame_offset = first - 1 + _first_number(files)
    bg.alpha = 1.0
    bg.display_depth = "BACK"
    bg.frame_method = "STRETCH"
    camera["dg_footage"] = str(result.footage)


def _first_number(files: list) -> int:
    """The frame number Blender reads from the first file's name (its last digits)."""
    digits = "".join(c if c.isdigit() else " " for c in files[0].stem).split()
    return int(digits[-1]) if digits else 0


def add_overlay(context, result: Result, camera, image, name: str, start: int = 0):
    """The silhouettes on a plane in the camera's view where they lie in the footage: the plane
    spans one silhouette image at its ``image_offset``, keyed per frame (result frame ``f`` at
    Blender frame ``f + 1 + start``)."""
    distance = float(camera["dg_plane_distance"])
    K = result.arrays["fit_K"]
    at_origin = K.copy()
    at_origin[:2, 2] = 0.0  # the plane's corners about the silhouette image's pixel (0, 0)
    corners = plane_corners(at_origin, (int(image.size[0]), int(image.size[1])), distance)
    plane = _textured_plane(context, result, camera, image, name, corners, start)
    offset = result.arrays["image_offset"] - K[:2, 2]
    location = np.column_stack([offset[:, 0] * distance / K[0, 0], -offset[:, 1] * distance / K[1, 1],
                                np.zeros(len(offset))])
    Keyer(plane, name=name).key("location", np.arange(1, result.n_frames + 1, dtype=float) + start,
                                location, group="Object Transforms")
    return plane


def add_background(camera, image, n_frames: int, alpha: float = 0.6) -> None:
    """The silhouettes as the camera's background image (seen in the camera view)."""
    data = camera.data
    data.show_background_images = True
    bg = data.background_images.new()
    bg.image = image
    _sequence_user(bg.image_user, n_frames)
    bg.alpha = alpha
    bg.display_depth = "BACK"
    bg.frame_method = "STRETCH"


def plane_corners(K: np.ndarray, size: tuple[int, int], distance: float) -> np.ndarray:
    """The image corners (4, 3) at ``distance`` in front of a Blender camera (its local frame)."""
    width, height = size
    uv = np.array([[0.0, height], [width, height], [width, 0.0], [0.0, 0.0]])  # counter-clockwise
    x = (uv[:, 0] - K[0, 2]) * distance / K[0, 0]
    y = -(uv[:, 1] - K[1, 2]) * distance / K[1, 1]
    return np.column_stack([x, y, np.full(4, -distance)])


def add_plane(context, result: Result, camera, image, name: str):
    """A plane beyond the walker filling the camera's view, textured with the silhouettes."""
    distance = float(camera["dg_plane_distance"])
    size = tuple(camera["dg_image_size"])
    corners = plane_corners(result.arrays["K"][0], size, distance)
    return _textured_plane(context, result, camera, image, name, corners)


def _textured_plane(context, result: Result, camera, image, name: str, corners: np.ndarray,
                    start: int = 0):
    """A quad with ``corners`` (4, 3) in camera space, showing the silhouette sequence ``image``."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(c) for c in corners], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32).ravel())
    mesh.update()
    mat, emit = emission_material(name)
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    _sequence_user(tex.image_user, result.n_frames, start)
    mat.node_tree.links.new(tex.outputs["Color"], emit.inputs["Color"])
    mat.node_tree.nodes.active = tex  # Workbench's texture colour shows the active image node
    mesh.materials.append(mat)
    plane = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(plane)
    plane.parent = camera  # plane space = camera space
    plane.hide_select = True
    plane["dg_role"] = "silhouettes"
    return plane
