"""Dual Gait for Blender: play estimated and true walks back on rigs, with the error in view.

Reads the folder ``dualgait track`` writes (``result.npz``, ``estimated.bvh``,
``silhouettes/``, ``evaluation.json``): File > Import > Dual Gait Result, the
"Dual Gait" tab of the 3D viewport's sidebar, and retargeting onto any rig.
Imports only ``bpy``, ``mathutils``, ``numpy`` and itself.
"""

from __future__ import annotations

import bpy

from . import operators, panel


class DUALGAIT_FH_result(bpy.types.FileHandler):
    """Drop a result.npz on the 3D viewport to import it."""

    bl_idname = "DUALGAIT_FH_result"
    bl_label = "Dual Gait Result"
    bl_import_operator = operators.DUALGAIT_OT_import_result.bl_idname
    bl_file_extensions = ".npz"

    @classmethod
    def poll_drop(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"


def menu_func_import(self, context):
    self.layout.operator(operators.DUALGAIT_OT_import_result.bl_idname,
                         text="Dual Gait Result (result.npz)")


classes = operators.classes + panel.classes + (DUALGAIT_FH_result,)


def _remove_menu_entries() -> None:
    """Take this add-on's entry out of File > Import (also one left by an earlier load of it)."""
    menu = bpy.types.TOPBAR_MT_file_import
    for func in list(menu._dyn_ui_initialize()):
        if getattr(func, "__name__", "") == menu_func_import.__name__ and \
                getattr(func, "__module__", "") == __name__:
            menu.remove(func)


def register():
    unregister()  # registering again replaces the earlier registration
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.dualgait = bpy.props.PointerProperty(type=panel.DualgaitSettings)
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    _remove_menu_entries()
    if "dualgait" in bpy.types.Scene.bl_rna.properties:
        del bpy.types.Scene.dualgait
    for cls in reversed(classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
