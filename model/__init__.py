"""dualgait.model: the dual gait generative models (KGGM, VGGM) and their manifolds.

Data flow: a rendered training set (``render.dataset``) -> :class:`KGGM` on its
kinematics and :class:`VGGM` on its appearances -> view manifold, kinematic and
visual gait manifolds, and the map between them -> one saved :class:`DualGaitModel`.
"""
