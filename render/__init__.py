"""dualgait.render: motions in, multi-view silhouettes and kinematics out.

Data flow: ``render.motion`` (BVH, forward kinematics, gait cycles) feeds the
renderers; nothing here needs Blender unless a bpy backend is asked for.
"""
