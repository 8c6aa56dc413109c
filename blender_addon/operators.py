"""Operators: import a result (File > Import), import a truth, retarget, save a bone map, preview.

Each is undoable, reports errors through ``self.report`` and leaves the
scene as it was when it fails (:class:`cleanup.Transaction`).
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from .errors import AddonInputError, atomic_path, reported

OBSERVATION_ITEMS = (
    ("BACKGROUND", "Camera Background", "The footage (video or images) as the camera's background, "
     "or without footage the silhouettes"),
    ("PLANE", "Image Plane", "The silhouettes on a plane beyond the walker, filling the camera's "
     "view or, over footage, where they lie in it (rendered too)"),
    ("BOTH", "Both", "Camera background and image plane"),
    ("NONE", "None", "No silhouettes"),
)


_ITEMS: list[tuple[str, str, str]] = []  # Blender needs Python to keep dynamic enum strings alive


def bone_map_items(self, context):
    from .layouts import builtin_maps

    if not _ITEMS:
        _ITEMS.append(("AUTO", "Detect", "The first shipped bone map that fits the rig"))
        _ITEMS.extend((n, n, m.description) for n, m in builtin_maps().items())
        _ITEMS.append(("FILE", "JSON File", "A bone map file (canonical joint -> bone name)"))
    return _ITEMS


class DUALGAIT_OT_import_result(bpy.types.Operator, ImportHelper):
    """Import a dualgait tracking result: the estimated walk, its latent variables and the silhouettes"""

    bl_idname = "import_anim.dualgait_result"
    bl_label = "Import Dual Gait Result"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".npz"
    filter_glob: StringProperty(default="result.npz;*.npz;people.json", options={"HIDDEN"})
    truth_path: StringProperty(name="Ground Truth", subtype="FILE_PATH",
                               description="Optional truth.npz (from render sequence) or BVH file")
    observation: EnumProperty(name="Silhouettes", items=OBSERVATION_ITEMS, default="BACKGROUND")
    sticks: BoolProperty(name="Stick Meshes", default=True,
                         description="Thin meshes along the bones, so renders show the armatures")

    def execute(self, context):
        from . import importer

        return importer.load(context, self.filepath, truth_path=bpy.path.abspath(self.truth_path),
                             observation_mode=self.observation, add_sticks=self.sticks,
                             report=self.report)


class DUALGAIT_OT_import_truth(bpy.types.Operator, ImportHelper):
    """Add the ground truth (truth.npz or BVH) as a second armature beside the estimate"""

    bl_idname = "dualgait.import_truth"
    bl_label = "Import Ground Truth"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".npz"
    filter_glob: StringProperty(default="*.npz;*.bvh", options={"HIDDEN"})

    def execute(self, context):
        from . import importer

        return importer.load_truth(context, self.filepath, report=self.report)


def _object(name: str, fallback):
    if not name:
        return fallback
    ob = bpy.data.objects.get(name)
    if ob is None:
        raise AddonInputError(None, f"no object named {name!r}")
    return ob


class DUALGAIT_OT_retarget(bpy.types.Operator):
    """Bake the estimate's walk onto a rig: rest-pose aligned, root scaled by leg length"""

    bl_idname = "dualgait.retarget"
    bl_label = "Retarget onto Rig"
    bl_options = {"REGISTER", "UNDO"}

    source: StringProperty(name="Source", description="Source armature (default: the panel's)")
    target: StringProperty(name="Target", description="Target armature (default: the panel's)")
    bone_map: EnumProperty(name="Bone Map", items=bone_map_items)
    map_path: StringProperty(name="Bone Map File", subtype="FILE_PATH")
    use_panel: BoolProperty(name="Use Panel Settings", default=True, options={"HIDDEN", "SKIP_SAVE"},
                            description="Take the bone map from the panel when none is given")

    def execute(self, context):
        from .cleanup import Transaction
        from .retarget import retarget

        settings = context.scene.dualgait
        bone_map = self.bone_map if self.properties.is_property_set("bone_map") or not self.use_panel \
            else settings.bone_map
        map_path = self.map_path or (settings.map_path if self.use_panel else "")
        def work() -> None:
            source = _object(self.source, settings.estimate)
            target = _object(self.target, settings.target)
            with Transaction(context):
                retarget(context, source, target, bone_map, map_path, report=self.report)

        return reported(self.report, work)


class DUALGAIT_OT_save_bone_map(bpy.types.Operator, ExportHelper):
    """Save the bone map of the target rig as JSON (canonical joint -> bone name)"""

    bl_idname = "dualgait.save_bone_map"
    bl_label = "Save Bone Map"
    bl_options = {"REGISTER"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    target: StringProperty(name="Target", description="Armature (default: the panel's target)")
    bone_map: EnumProperty(name="Bone Map", items=bone_map_items)
    map_path: StringProperty(name="Bone Map File", subtype="FILE_PATH")

    def execute(self, context):
        from .layouts import map_to_json
        from .retarget import choose_map

        settings = context.scene.dualgait
        bone_map = self.bone_map if self.properties.is_property_set("bone_map") else settings.bone_map
        def work() -> str:
            target = _object(self.target, settings.target)
            if target is None or target.type != "ARMATURE":
                raise AddonInputError(None, "choose a target armature")
            chosen, joints = choose_map(target, bone_map, self.map_path or settings.map_path)
            text = map_to_json(target.name, joints, f"bones of {target.name} ({chosen.name} map), "
                               "saved by the Dual Gait add-on")
            path = bpy.path.abspath(self.filepath)
            with atomic_path(path) as tmp:
                tmp.write_text(text, encoding="utf-8")
            return f"bone map of {target.name} saved to {path}"

        return reported(self.report, work)


class DUALGAIT_OT_render_preview(bpy.types.Operator, ExportHelper):
    """Render the current frame through the scene camera to a PNG (estimate over the silhouette)"""

    bl_idname = "dualgait.render_preview"
    bl_label = "Render Preview PNG"
    bl_options = {"REGISTER"}

    filename_ext = ".png"
    filter_glob: StringProperty(default="*.png", options={"HIDDEN"})
    engine: EnumProperty(name="Engine", items=(
        ("BLENDER_WORKBENCH", "Workbench", "Fast; needs OpenGL"),
        ("CYCLES", "Cycles", "Works without OpenGL")), default="BLENDER_WORKBENCH")

    def execute(self, context):
        from .preview import render_png

        def work() -> str:
            return f"preview written to {render_png(context.scene, self.filepath, self.engine)}"

        return reported(self.report, work)


classes = (DUALGAIT_OT_import_result, DUALGAIT_OT_import_truth, DUALGAIT_OT_retarget,
           DUALGAIT_OT_save_bone_map, DUALGAIT_OT_render_preview)
