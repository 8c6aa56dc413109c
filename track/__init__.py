"""dualgait.track: estimate a walk from silhouettes (Section VI of the paper).

The package is callable: ``dualgait.track(model, source, ...)`` is :func:`dualgait.track.run.track`,
the one call from a fitted model and a video, mask folder, sequence folder or mask array to a
:class:`~dualgait.track.result.TrackResult`.
"""

import sys
import types


class _CallablePackage(types.ModuleType):
    """A package whose call tracks: ``dualgait.track`` is both the subpackage and the facade."""

    def __call__(self, model, source, algorithm="alg3", seed=0, camera=None, **kwargs):
        """Track ``source`` with ``model``: :func:`dualgait.track.run.track`."""
        from dualgait.track.run import track

        return track(model, source, algorithm, seed, camera, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
