"""Import a tracking result folder: estimate armature, latents, observation and optional truth."""

from __future__ import annotations

import bpy

from . import estimate, observation, sticks, truth
from .cleanup import Transaction
from .errors import AddonInputError, reported
from .layouts import detect
from .results import read_results

OBSERVATION_MODES = ("NONE", "BACKGROUND", "PLANE", "BOTH")


def set_scene_time(scene, fps: float, n_frames: int) -> None:
    """The scene's frame rate (``fps / fps_base``) and frame range 1..n_frames."""
    scene.render.fps = max(1, int(round(fps)))
    scene.render.fps_base = scene.render.fps / fps
    scene.frame_start, scene.frame_end = 1, n_frames
    scene.frame_set(1)


def load(context, filepath, *, truth_path: str = "", observation_mode: str = "BACKGROUND",
         add_sticks: bool = True, report=print) -> set[str]:
    """Import the result at ``filepath`` (its folder or ``result.npz``; a ``--all-people`` folder
    or its ``people.json``: one armature per person, through one camera); ``{'FINISHED'}`` or
    ``{'CANCELLED'}`` after an error report, leaving the scene as it was."""
    return reported(report, lambda: "imported " + ", ".join(
        o.name for o in _load(context, filepath, truth_path, observation_mode, add_sticks, report)))


def _load(context, filepath, truth_path, mode, add_sticks, report) -> list:
    if mode not in OBSERVATION_MODES:
        raise AddonInputError(None, f"observation must be one of {', '.join(OBSERVATION_MODES)}")
    results = read_results(filepath)  # everything is checked before anything is built
    result = results[0]  # the camera, the footage and the scene's time are the first person's
    canonical = [detect(r.header.names, r.bvh)[1] for r in results]
    if truth_path and len(results) > 1:
        raise AddonInputError(truth_path, "a ground truth goes with one result, not several people")
    checked_truth = truth.check_truth(truth_path) if truth_path else None
    footage = result.placed and result.has_image and result.footage is not None
    # the people of one video, each at their own frames: Blender frame 1 is the earliest one's first
    firsts = [int(r.arrays["image_frames"][0]) if r.has_image else 0 for r in results]
    first = min(firsts)
    starts = [f - first for f in firsts]
    if result.placed and result.footage is None:
        report({"WARNING"}, f"{result.folder}: its footage ({(result.meta.get('source') or {}).get('path')}) "
               "is not found beside the result or where it was tracked")
    if footage and int(result.meta["source"].get("rotation_deg", 0)):
        report({"WARNING"}, f"{result.footage}: the video asks to be turned "
               f"{result.meta['source']['rotation_deg']} deg; Blender may show it unturned")
    if mode != "NONE" and not result.silhouettes and not footage:
        report({"WARNING"}, f"{result.folder}: no silhouettes to show")
    if mode in ("PLANE", "BOTH") and not (result.calibrated or footage):
        report({"WARNING"}, "uncalibrated result: the silhouettes are the camera's background only")
    scene = context.scene
    made, estimates = [], []
    with Transaction(context):
        if context.object is not None and context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        set_scene_time(scene, result.fps, max(s + r.n_frames for s, r in zip(starts, results)))
        for k, (r, bones, start) in enumerate(zip(results, canonical, starts)):
            est = estimate.import_estimate(context, r, bones, k, start)
            estimates.append(est)
            made.append(est)
            if add_sticks:
                made.append(sticks.add_sticks(est, estimate.person_colour(k)[0]))
        est = estimates[0]
        scene_name = result.folder.parent.name if len(results) > 1 else result.name
        cam = observation.add_camera(context, result, est, f"{scene_name} camera")
        made.append(cam)
        if len(results) > 1 and all(r.placed for r in results):
            observation.beyond_everyone(cam, results)
        if footage:
            if mode in ("BACKGROUND", "BOTH"):
                observation.add_footage_background(cam, result, first)
            if mode in ("PLANE", "BOTH"):
                for r, start in zip(results, starts):
                    if r.silhouettes:
                        image = observation.silhouette_image(r, f"{r.name} silhouettes")
                        made.append(observation.add_overlay(context, r, cam, image, f"{r.name} silhouettes",
                                                            start))
        elif mode != "NONE" and result.silhouettes:
            image = observation.silhouette_image(result, f"{result.name} silhouettes")
            if mode in ("BACKGROUND", "BOTH") or not result.calibrated:
                observation.add_background(cam, image, result.n_frames)
            if mode in ("PLANE", "BOTH") and result.calibrated:
                made.append(observation.add_plane(context, result, cam, image,
                                                  f"{result.name} silhouettes"))
        true = None
        if checked_truth is not None:
            true = truth.import_truth(context, truth_path, checked_truth, result.n_frames,
                                      f"{result.name} truth", report)
            made.append(true)
            if add_sticks:
                made.append(sticks.add_sticks(true, truth.TRUTH_RGB))
        settings = scene.dualgait
        settings.estimate = est
        if true is not None:
            settings.truth = true
        for ob in context.view_layer.objects:
            ob.select_set(False)
        for ob in estimates:
            ob.select_set(True)
        context.view_layer.objects.active = est
        scene.frame_set(1)
    return made


def load_truth(context, filepath, *, report=print) -> set[str]:
    """Add a truth armature (``truth.npz`` or BVH) beside the scene's estimate."""
    def work() -> str:
        checked = truth.check_truth(filepath)
        settings = context.scene.dualgait
        est = settings.estimate
        n_frames = int(est["dg_frames"]) if est is not None and "dg_frames" in est else \
            context.scene.frame_end - context.scene.frame_start + 1
        name = f"{est.name.removesuffix(' estimate')} truth" if est is not None else "truth"
        with Transaction(context):
            arm = truth.import_truth(context, filepath, checked, n_frames, name, report)
            sticks.add_sticks(arm, truth.TRUTH_RGB)
            settings.truth = arm
        return f"imported {arm.name}"

    return reported(report, work)
