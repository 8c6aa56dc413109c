"""The estimate armature: ``estimated.bvh`` through Blender's BVH importer, latents as custom properties.

The latent variables and the errors are keyed, one value per frame with
constant interpolation, as custom properties of the armature object (``dg_``
names, listed by :func:`latent_series`); angles are radians with the ANGLE
subtype, so Blender shows degrees. Errors that were not evaluated on a frame
are keyed as -1.
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from .animation import Keyer
from .axes import to_blender
from .errors import AddonInputError
from .results import Result

ESTIMATE_RGB = (0.1, 0.85, 0.2)  # as the paper's Fig. 12: estimate green, truth red
PALETTE = {"estimate": "THEME03", "truth": "THEME01"}
# the people of a multi-person result, in turn: green first, then colours apart from it and red
PEOPLE_RGB = ((0.1, 0.85, 0.2), (0.1, 0.45, 1.0), (1.0, 0.75, 0.05), (0.85, 0.2, 0.95), (0.05, 0.85, 0.9),
              (1.0, 0.45, 0.1))
PEOPLE_PALETTE = ("THEME03", "THEME04", "THEME09", "THEME06", "THEME08", "THEME02")
NOT_EVALUATED = -1.0
ANKLE_HEIGHT_M = 0.08  # where an in-place (uncalibrated) walker's lowest ankle is put
GROUP = "Dual Gait"


def _uids(collection) -> set[int]:
    return {b.session_uid for b in collection}


def import_bvh_armature(context, path, scale: float, name: str, use_fps_scale: bool = False,
                        frame_start: int = 1):
    """Blender's own BVH importer (Y up, -Z forward: ``(x, y, z) -> (x, -z, y)``); the new armature,
    its first key at ``frame_start``."""
    before = _uids(bpy.data.objects)
    try:
        status = bpy.ops.import_anim.bvh(filepath=str(path), global_scale=scale, frame_start=frame_start,
                                         use_fps_scale=use_fps_scale, update_scene_fps=False,
                                         update_scene_duration=False, rotate_mode="NATIVE",
                                         axis_forward="-Z", axis_up="Y")
    except (AttributeError, RuntimeError, KeyError) as err:
        raise AddonInputError(path, f"Blender's BVH importer failed ({err})") from None
    new = [o for o in bpy.data.objects if o.session_uid not in before and o.type == "ARMATURE"]
    if status != {"FINISHED"} or len(new) != 1:
        raise AddonInputError(path, f"Blender's BVH importer made no armature ({status})")
    arm = new[0]
    arm.name = arm.data.name = name
    if arm.animation_data is not None and arm.animation_data.action is not None:
        arm.animation_data.action.name = name
    return arm


def style_armature(arm, role: str, palette: str | None = None) -> None:
    """Bone colours per role (estimate green, truth red) or ``palette``; drawn in front of meshes."""
    arm.show_in_front = True
    arm["dg_role"] = role
    for bone in arm.data.bones:
        if hasattr(bone, "color"):  # Blender 4.0+
            bone.color.palette = palette or PALETTE.get(role, "DEFAULT")


def person_colour(k: int) -> tuple[tuple[float, float, float], str]:
    """The stick colour and bone palette of the ``k``-th person of a result (0: the estimate's green)."""
    return PEOPLE_RGB[k % len(PEOPLE_RGB)], PEOPLE_PALETTE[k % len(PEOPLE_PALETTE)]


def latent_series(result: Result) -> list[tuple[str, np.ndarray, dict]]:
    """(property name, per-frame values, UI settings) for every latent variable and error."""
    a = result.arrays
    angle = {"subtype": "ANGLE"}
    out = [
        ("dg_phase", a["phase"], {**angle, "description": "Pose phase in the gait cycle (0: left heel "
                                  "strike)"}),
        ("dg_phase_std", a["phase_std"], {**angle, "description": "Posterior spread of the phase"}),
        ("dg_view", np.radians(a["view_deg"]), {**angle, "description": "View angle: the camera's "
                                                "azimuth from the walker's front, counter-clockwise "
                                                "seen from above"}),
        ("dg_view_std", np.radians(a["view_std"]), {**angle, "description": "Spread of the view"}),
        ("dg_gait_angle", a["gait_angle"], {**angle, "description": "Gait variable along the gait "
                                            "manifold"}),
        ("dg_gait_std", a["gait_std"], {**angle, "description": "Spread of the gait variable"}),
        ("dg_valid", a["valid"].astype(float), {"min": 0.0, "max": 1.0, "description": "1 where the "
                                                "likelihood used the frame"}),
    ]
    for k, shape in enumerate(result.shape_names):
        out.append((f"dg_shape_{shape}", a["shape_weights"][:, k],
                    {"min": 0.0, "max": 1.0, "description": f"Weight of shape model {shape}"}))
    labels = {"err1_mm": "ERR-I: 3-D joint error with the hips aligned (mm)",
              "err2_mm": "ERR-II: 3-D joint error in the world (mm)",
              "view_err_deg": "Error of the view angle (degrees)"}
    for key, values in result.evaluation.items():
        out.append((f"dg_{key}", np.where(np.isfinite(values), values, NOT_EVALUATED),
                    {"description": f"{labels[key]}; -1 where not evaluated"}))
    return out


def add_latents(arm, result: Result, start: int = 0) -> None:
    """Key every latent series on ``arm`` (into its BVH action; result frame ``f`` at Blender frame
    ``f + 1 + start``) and store the result's facts."""
    frames = np.arange(1, result.n_frames + 1, dtype=float) + start
    keyer = Keyer(arm)
    for name, values, ui in latent_series(result):
        arm[name] = float(values[0])
        arm.id_properties_ui(name).update(**ui)
        keyer.key(f'["{bpy.utils.escape_identifier(name)}"]', frames, values, group=GROUP,
                  interpolation="CONSTANT")
    meta = result.meta
    arm["dg_result"] = str(result.folder)
    arm["dg_algorithm"] = str(meta.get("algorithm", "?"))
    arm["dg_frames"] = result.n_frames
    arm["dg_fps"] = result.fps
    arm["dg_calibrated"] = result.calibrated
    arm["dg_shape_names"] = json.dumps(result.shape_names)
    arm["dg_flags"] = json.dumps({str(k): str(v) for k, v in dict(meta.get("flags") or {}).items()})
    for key, values in result.evaluation.items():
        finite = values[np.isfinite(values)]
        if finite.size:
            arm[f"dg_{key}_mean"] = float(finite.mean())


def foot_lift(result: Result) -> float:
    """For an uncalibrated (in-place) result: how far to raise it to put the feet on the floor."""
    ankles = result.world_joints()[:, [11, 14], 1]  # lfoot, rfoot heights (Y up)
    return float(ANKLE_HEIGHT_M - np.nanmin(ankles))


def place_armature(arm, result: Result, start: int = 0) -> None:
    """Key the in-place armature's object transform so it walks where the fitted camera sees its
    person: turned by ``fit_heading`` about the vertical, at ``fit_hip3d`` on the ground."""
    hip = result.arrays["fit_hip3d"]
    frames = np.arange(1, result.n_frames + 1, dtype=float) + start
    location = to_blender(hip * [1.0, 0.0, 1.0]) + [0.0, 0.0, float(hip[0, 1] - result.root_position_m[1])]
    arm.rotation_mode = "XYZ"
    keyer = Keyer(arm)
    keyer.key("location", frames, location, group="Object Transforms")
    keyer.key("rotation_euler", frames, np.column_stack([np.zeros((len(frames), 2)),
                                                          result.arrays["fit_heading"]]),
              group="Object Transforms")


def import_estimate(context, result: Result, canonical: dict[str, str], person: int = 0, start: int = 0):
    """The estimate armature with its action, latent properties and canonical bone map; placed on
    its person through a fitted camera when the result has one; in the ``person``-th colour,
    result frame ``f`` at Blender frame ``f + 1 + start``."""
    arm = import_bvh_armature(context, result.bvh, result.unit_m, f"{result.name} estimate",
                              frame_start=1 + start)
    if result.placed:
        place_armature(arm, result, start)
    elif not result.calibrated:
        arm.location.z = foot_lift(result)
    style_armature(arm, "estimate", person_colour(person)[1])
    arm["dg_canonical"] = json.dumps(canonical)
    if result.person is not None:
        arm["dg_person"] = result.person
    add_latents(arm, result, start)
    arm["dg_start"] = start
    return arm
