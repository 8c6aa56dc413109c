"""Actions and F-curves, keyed in bulk, for Blender 4.2 to 5.x.

Blender 4.4 made actions layered (an action holds slots; an ID animates
through its slot's channel bag) and 5.0 dropped ``Action.fcurves``; this
module branches on that as Blender's BVH importer does: ``action.slots.new``,
``anim_utils.action_ensure_channelbag_for_slot``, ``channelbag.fcurves.new``,
then ``keyframe_points.add(n)`` and one ``foreach_set`` per curve.
"""

from __future__ import annotations

import bpy
import numpy as np

LAYERED = bpy.app.version >= (4, 4, 0)  # actions with slots and channel bags


class Keyer:
    """The F-curves of one action assigned to one ID (object, camera data, ...)."""

    def __init__(self, owner, action=None, name: str | None = None):
        """Key into ``action`` (the owner's current one when None, else a new one named ``name``)."""
        self.owner = owner
        adt = owner.animation_data_create()
        if action is None:
            action = adt.action
        if action is None:
            action = bpy.data.actions.new(name or owner.name)
        self.action = action
        if LAYERED:
            from bpy_extras import anim_utils

            slot = adt.action_slot if adt.action == action and adt.action_slot else None
            if slot is None:
                slot = next((s for s in action.slots if s.target_id_type == owner.id_type), None) \
                    or action.slots.new(owner.id_type, owner.name)
            adt.action = action
            adt.action_slot = slot
            self.slot = slot
            self._curves = anim_utils.action_ensure_channelbag_for_slot(action, slot).fcurves
        else:
            adt.action = action
            self.slot = None
            self._curves = action.fcurves

    def curve(self, data_path: str, index: int = 0, group: str | None = None):
        old = self._curves.find(data_path, index=index)
        if old is not None:
            self._curves.remove(old)
        if LAYERED:
            return self._curves.new(data_path, index=index, group_name=group or "")
        return self._curves.new(data_path, index=index, action_group=group or "")

    def key(self, data_path: str, frames: np.ndarray, values: np.ndarray, group: str | None = None,
            interpolation: str | None = None) -> None:
        """Key ``values`` (F,) or (F, n) at ``frames`` (F,) on ``data_path`` (indices 0..n-1)."""
        values = np.asarray(values, dtype=float)
        columns = values.reshape(len(values), -1)
        for index in range(columns.shape[1]):
            fc = self.curve(data_path, index, group)
            points = fc.keyframe_points
            points.add(len(frames))
            points.foreach_set("co", np.column_stack([frames, columns[:, index]])
                               .astype(np.float32).ravel())
            if interpolation is not None:
                for p in points:
                    p.interpolation = interpolation
            fc.update()


def remove_action(action) -> None:
    """Remove an action data-block, if it is still there."""
    if action is not None and action.name in bpy.data.actions:
        bpy.data.actions.remove(action)
