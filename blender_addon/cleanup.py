"""All or nothing: an operator that fails leaves no half-built objects or data-blocks behind.

:class:`Transaction` notes which data-blocks exist and the scene settings an
operator may change; when the block raises, every data-block made since is
removed (objects first) and the settings, selection and animation
assignments are put back. Undo covers the success case.
"""

from __future__ import annotations

import bpy

COLLECTIONS = ("objects", "armatures", "actions", "cameras", "meshes", "materials", "images",
               "collections", "node_groups", "lights", "texts", "worlds")
SCENE_SETTINGS = ("frame_start", "frame_end", "frame_current", "camera")
RENDER_SETTINGS = ("fps", "fps_base", "resolution_x", "resolution_y", "resolution_percentage")


def _uid(block) -> int:
    return block.session_uid if hasattr(block, "session_uid") else block.as_pointer()


class Transaction:
    """``with Transaction(context):`` undoes the block's Blender changes if it raises."""

    def __init__(self, context):
        self.context = context

    def __enter__(self) -> "Transaction":
        scene = self.context.scene
        self.scene = scene
        self.before = {name: {_uid(b) for b in getattr(bpy.data, name)} for name in COLLECTIONS}
        self.scene_settings = {k: getattr(scene, k) for k in SCENE_SETTINGS}
        self.render_settings = {k: getattr(scene.render, k) for k in RENDER_SETTINGS}
        self.selected = [o for o in scene.objects if o.select_get()]
        self.active = self.context.view_layer.objects.active
        self.animation = {}
        self.unanimated = {ob.name for ob in bpy.data.objects if ob.animation_data is None}
        for ob in bpy.data.objects:
            adt = ob.animation_data
            if adt is not None:
                self.animation[ob.name] = (adt.action, getattr(adt, "action_slot", None))
        settings = getattr(scene, "dualgait", None)
        self.addon_settings = {k: getattr(settings, k) for k in settings.__annotations__} \
            if settings is not None else {}
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            return False
        if self.context.object is not None and self.context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        for ob in bpy.data.objects:  # put back what animated the objects that were there
            if ob.name in self.animation and ob.animation_data is not None:
                action, slot = self.animation[ob.name]
                ob.animation_data.action = action
                if slot is not None:
                    ob.animation_data.action_slot = slot
            elif ob.name in self.unanimated and ob.animation_data is not None:
                ob.animation_data_clear()
        for name in COLLECTIONS:
            blocks = getattr(bpy.data, name)
            for block in [b for b in blocks if _uid(b) not in self.before[name]]:
                blocks.remove(block)
        scene = self.scene
        for k, v in self.render_settings.items():
            setattr(scene.render, k, v)
        for k, v in self.scene_settings.items():
            if k == "camera" and v is not None and v.name not in bpy.data.objects:
                v = None
            setattr(scene, k, v)
        settings = getattr(scene, "dualgait", None)
        for k, v in self.addon_settings.items():
            try:
                setattr(settings, k, v)
            except (ReferenceError, TypeError):
                pass
        for ob in scene.objects:
            ob.select_set(ob in self.selected)
        self.context.view_layer.objects.active = self.active
        return False
