"""The "Dual Gait" tab of the 3D viewport's sidebar (N panel), and the scene settings it edits."""

from __future__ import annotations

import json
import math

import bpy
from bpy.props import EnumProperty, PointerProperty, StringProperty

from .operators import (
    DUALGAIT_OT_import_result,
    DUALGAIT_OT_import_truth,
    DUALGAIT_OT_render_preview,
    DUALGAIT_OT_retarget,
    DUALGAIT_OT_save_bone_map,
    bone_map_items,
)


def _is_armature(self, ob) -> bool:
    return ob.type == "ARMATURE"


class DualgaitSettings(bpy.types.PropertyGroup):
    estimate: PointerProperty(name="Estimate", type=bpy.types.Object, poll=_is_armature,
                              description="The imported estimate (the retargeting source)")
    truth: PointerProperty(name="Truth", type=bpy.types.Object, poll=_is_armature)
    target: PointerProperty(name="Target Rig", type=bpy.types.Object, poll=_is_armature,
                            description="The rig to bake the walk onto")
    bone_map: EnumProperty(name="Bone Map", items=bone_map_items,
                           description="Which target bone plays each canonical joint")
    map_path: StringProperty(name="Bone Map File", subtype="FILE_PATH",
                             description="A bone map JSON file (for 'JSON File')")


def _deg(value: float) -> str:
    return f"{math.degrees(value):.0f}\N{DEGREE SIGN}"


def frame_summary(est, frame: int) -> list[str]:
    """The current frame's values of an estimate armature, as lines of text."""
    lines = []
    if "dg_phase" in est:
        lines.append(f"Phase  {_deg(est['dg_phase'])} \N{PLUS-MINUS SIGN} {_deg(est['dg_phase_std'])}"
                     f"  ({est['dg_phase'] / (2 * math.pi):.0%} of the cycle)")
    if "dg_view" in est:
        lines.append(f"View  {_deg(est['dg_view'])} \N{PLUS-MINUS SIGN} {_deg(est['dg_view_std'])}")
    if "dg_gait_angle" in est:
        lines.append(f"Gait  {_deg(est['dg_gait_angle'])} \N{PLUS-MINUS SIGN} "
                     f"{_deg(est['dg_gait_std'])}")
    for key, label, unit in (("dg_err1_mm", "ERR-I", " mm"), ("dg_err2_mm", "ERR-II", " mm"),
                             ("dg_view_err_deg", "View error", "\N{DEGREE SIGN}")):
        if key in est:
            value = est[key]
            lines.append(f"{label}  {value:.0f}{unit}" if value >= 0 else f"{label}  not evaluated")
    flags = json.loads(est.get("dg_flags", "{}"))
    reason = flags.get(str(frame - 1))
    if est.get("dg_valid", 1.0) < 0.5 or reason:
        lines.append(f"Flagged: {reason or 'not used by the likelihood'}")
    return lines


class DUALGAIT_PT_panel(bpy.types.Panel):
    bl_idname = "DUALGAIT_PT_panel"
    bl_label = "Dual Gait"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Dual Gait"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        settings = scene.dualgait
        layout.operator(DUALGAIT_OT_import_result.bl_idname, text="Import Result", icon="IMPORT")
        est = settings.estimate
        if est is None:
            layout.label(text="Import a tracker result (result.npz)")
            return
        header, body = layout.panel("dualgait_result", default_closed=True)
        header.label(text=est.name, icon="ARMATURE_DATA")
        if body is not None:
            body.prop(settings, "estimate")
            body.label(text=f"{est.get('dg_algorithm', '?')}")
            body.label(text=f"{est.get('dg_frames', '?')} frames at {est.get('dg_fps', 0):g} fps, "
                       f"{'calibrated' if est.get('dg_calibrated') else 'uncalibrated'}")
            if "dg_err1_mm_mean" in est:
                body.label(text=f"ERR-I mean {est['dg_err1_mm_mean']:.0f} mm")
            body.prop(settings, "truth")
            body.operator(DUALGAIT_OT_import_truth.bl_idname, icon="IMPORT")
        header, body = layout.panel("dualgait_frame", default_closed=False)
        header.label(text=f"Frame {scene.frame_current}", icon="TIME")
        if body is not None:
            col = body.column(align=True)
            for line in frame_summary(est, scene.frame_current):
                col.label(text=line)
            names = json.loads(est.get("dg_shape_names", "[]"))
            if names:
                col = body.column(align=True)
                col.label(text="Shape weights")
                for name in names:
                    if f"dg_shape_{name}" in est:
                        path = bpy.utils.escape_identifier(f"dg_shape_{name}")
                        col.prop(est, f'["{path}"]', text=name, slider=True)
        header, body = layout.panel("dualgait_retarget", default_closed=False)
        header.label(text="Retarget", icon="OUTLINER_OB_ARMATURE")
        if body is not None:
            body.prop(settings, "target")
            body.prop(settings, "bone_map")
            if settings.bone_map == "FILE":
                body.prop(settings, "map_path")
            row = body.row(align=True)
            row.operator(DUALGAIT_OT_retarget.bl_idname, icon="ACTION")
            row.operator(DUALGAIT_OT_save_bone_map.bl_idname, text="", icon="FILE_TICK")
        header, body = layout.panel("dualgait_view", default_closed=True)
        header.label(text="View", icon="CAMERA_DATA")
        if body is not None:
            body.operator("view3d.view_camera", text="Camera View")
            body.operator(DUALGAIT_OT_render_preview.bl_idname, icon="RENDER_STILL")


classes = (DualgaitSettings, DUALGAIT_PT_panel)
