"""dualgait: estimate how a person walks, in 3-D, from one ordinary camera.

The pipeline in five calls (Zhang & Fan 2010, with extensions)::

    import dualgait
    dualgait.render_training(motions, characters, "train")   # silhouettes of walks
    model = dualgait.fit("train")                             # KGGM, VGGM, manifolds
    model.save("model.npz"); model = dualgait.load_model("model.npz")
    result = dualgait.track(model, "walk.mp4")               # pose, view, shape, gait
    result.save("result"); result.to_bvh("walk.bvh")
    report = dualgait.evaluate(result, "sequence/truth.npz")  # ERR-I, ERR-II, ...

Functions
---------
render_training
    Render a training set (gaits x characters x views x poses).
fit
    Fit the dual gait model to a training set.
load_model
    Read a model file.
track
    Estimate a walk from a video, a folder of masks, a sequence folder or an array
    (``dualgait.track`` is also the tracking subpackage; calling it runs ``track.run.track``).
evaluate
    Score a result against a sequence's ground truth.

The command line is ``dualgait`` (``dualgait --help``); the library lives in
``dualgait.render`` (motion capture and rendering), ``dualgait.model`` and ``dualgait.track``.
"""

from dualgait import track  # the subpackage, callable: track(model, source, ...) is track.run.track
from dualgait.api import evaluate, fit, load_model, render_training

__all__ = ["render_training", "fit", "load_model", "track", "evaluate"]
