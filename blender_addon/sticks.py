"""Stick meshes: a thin box along every bone, deformed by its armature, so renders show the rig.

Armatures are not rendered; a stick mesh is (in any engine) and stays in
step with the armature through an Armature modifier, one vertex group per
bone, every vertex weighted 1 to its own bone.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Vector

BOX = np.array([[x, y, z] for y in (0.0, 1.0) for x, z in ((-1, -1), (1, -1), (1, 1), (-1, 1))], float)
BOX_FACES = [(0, 1, 2, 3), (7, 6, 5, 4), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]


def emission_material(name: str):
    """A new material whose only shader is an Emission into the output; (material, emission node)."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0):
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    emit = nodes.new("ShaderNodeEmission")
    mat.node_tree.links.new(emit.outputs["Emission"], out.inputs["Surface"])
    return mat, emit


def material(name: str, rgb: tuple[float, float, float]):
    """A flat colour: ``diffuse_color`` for Workbench, an Emission shader for Cycles and EEVEE."""
    mat, emit = emission_material(name)
    mat.diffuse_color = (*rgb, 1.0)
    emit.inputs["Color"].default_value = (*rgb, 1.0)
    return mat


def add_sticks(armature, rgb: tuple[float, float, float], radius: float = 0.015, name: str | None = None):
    """A mesh object of boxes along ``armature``'s bones (rest pose), skinned rigidly to them."""
    verts, faces, groups = [], [], []
    for bone in armature.data.bones:
        length = bone.length
        if length < 1e-6:
            continue
        r = min(radius, 0.3 * length)
        frame = bone.matrix_local.to_3x3()
        head = bone.head_local
        start = len(verts)
        for x, y, z in BOX:
            verts.append(head + frame @ Vector((x * r, y * length, z * r)))
        faces += [tuple(start + i for i in f) for f in BOX_FACES]
        groups.append((bone.name, range(start, start + len(BOX))))
    mesh = bpy.data.meshes.new(name or f"{armature.name} sticks")
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    mesh.update()
    mesh.materials.append(material(mesh.name, rgb))
    ob = bpy.data.objects.new(mesh.name, mesh)
    for collection in armature.users_collection:
        collection.objects.link(ob)
    ob.parent = armature  # mesh space = armature space
    for bone_name, indices in groups:
        ob.vertex_groups.new(name=bone_name).add(list(indices), 1.0, "REPLACE")
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = armature
    ob.hide_select = True
    return ob
