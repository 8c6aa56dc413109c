"""A still of the current frame through the scene camera, written to a PNG, atomically.

Workbench with flat lighting and texture colours shows the silhouette plane's
image and the stick meshes' colours as they are (the estimate green, the
truth red, the silhouette white on black); Cycles, which needs no OpenGL,
sees the same through emission shaders. The scene's render settings are put
back afterwards.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

import bpy

from .errors import AddonInputError, atomic_path

ENGINES = ("BLENDER_WORKBENCH", "CYCLES")
BACKGROUND_RGB = (0.05, 0.05, 0.08)


@contextmanager
def _kept(owner, names: tuple[str, ...]):
    saved = {n: getattr(owner, n) for n in names}
    try:
        yield owner
    finally:
        for n, v in saved.items():
            setattr(owner, n, v)


def render_png(scene, path: str | os.PathLike, engine: str = "BLENDER_WORKBENCH", *,
               transparent: bool = False) -> Path:
    """Render ``scene``'s current frame through its camera to ``path`` (PNG, RGB; RGBA on a
    ``transparent`` film, to lay over the footage)."""
    if engine not in ENGINES:
        raise AddonInputError(None, f"engine must be one of {', '.join(ENGINES)}")
    if scene.camera is None:
        raise AddonInputError(None, "the scene has no camera (import a result first)")
    path = Path(bpy.path.abspath(str(path)))
    r = scene.render
    img = r.image_settings
    with atomic_path(path) as tmp:
        with _kept(r, ("engine", "filepath", "film_transparent", "use_file_extension")), \
                _kept(img, ("file_format", "color_mode", "color_depth")), \
                _kept(scene.view_settings, ("view_transform", "look")), \
                _kept(scene.display.shading, ("light", "color_type", "background_type",
                                              "background_color")):
            r.engine = engine
            r.filepath, r.use_file_extension, r.film_transparent = str(tmp), False, transparent
            img.file_format, img.color_mode, img.color_depth = "PNG", "RGBA" if transparent else "RGB", "8"
            scene.view_settings.view_transform, scene.view_settings.look = "Standard", "None"
            if engine == "BLENDER_WORKBENCH":
                s = scene.display.shading
                s.light, s.color_type = "FLAT", "TEXTURE"
                s.background_type, s.background_color = "VIEWPORT", BACKGROUND_RGB
            else:
                scene.cycles.samples, scene.cycles.use_denoising = 4, False
            bpy.ops.render.render(write_still=True, scene=scene.name)
        if not os.path.getsize(tmp):
            raise AddonInputError(path, "Blender wrote no image")
    return path
