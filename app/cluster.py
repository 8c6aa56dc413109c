"""Ray execution: training shards and tracking jobs as Ray tasks (the ``cluster`` extra).

Nothing here imports Ray until a job asks for it, so ``dualgait`` runs without it.
Every node must reach the output folder by the same path (a shared filesystem);
each task checks that with a probe file the driver writes, and a node that
cannot see it fails the job in one line. Tasks of a lost node are retried on
the others (``max_retries``); a killed driver leaves the shards finished so far,
which a re-run keeps (their writes are atomic).
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from dualgait.render.dataset import ShardTask, render_shard_file
from dualgait.render.errors import DualgaitInputError

MISSING_RAY = "--ray needs Ray: pip install 'dualgait[cluster]'"
SHARED_FOLDER = ("the output folder must be on a filesystem every node mounts at the same path "
                 "(see 'Running on a Ray cluster' in the README)")


@dataclass(frozen=True)
class ClusterSettings:
    """How tasks ask the cluster for resources, and how often a lost task is retried."""

    max_retries: int = 3  # retries of a task whose worker or node died
    bpy_cpus: float = 1.0  # CPUs a Blender task holds
    cycles_gpus: float = 1.0  # GPUs a Blender task holds when Cycles renders and the cluster has GPUs
    light_cpus: float = 1.0  # CPUs a raster/pyrender shard or a tracking job holds


def import_ray():
    """The ``ray`` module, or a one-line error naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise DualgaitInputError(None, MISSING_RAY) from None
    return ray


@contextmanager
def connected(address: str | None = "local") -> Iterator[Any]:
    """Connect to the cluster at ``address`` for the block; yield ``ray``.

    ``address``: ``"auto"`` (the cluster this machine belongs to), ``HOST:PORT``,
    ``ray://HOST:PORT`` (Ray Client) or ``"local"`` (start a private Ray here).
    """
    import logging

    ray = import_ray()
    if ray.is_initialized():  # a caller's own session: use it, leave it open
        yield ray
        return
    own = {"include_dashboard": False} if address in (None, "local") else {}
    try:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False, **own)
    except (ConnectionError, ValueError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise DualgaitInputError(None, f"--ray {address or '(local)'}: cannot connect: {first}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def shard_options(backend: str, cluster: dict[str, float], settings: ClusterSettings) -> dict:
    """Ray task options for one shard of ``backend`` on a cluster with ``cluster`` resources."""
    opts: dict[str, Any] = {"max_retries": settings.max_retries}
    if backend == "bpy":
        opts["num_cpus"] = settings.bpy_cpus
        engine = os.environ.get("DUALGAIT_BPY_ENGINE", "").lower()
        if engine == "cycles" and cluster.get("GPU", 0) > 0:
            opts["num_gpus"] = settings.cycles_gpus
        if engine:  # the workers render with the engine the driver was told to use
            opts["runtime_env"] = {"env_vars": {"DUALGAIT_BPY_ENGINE": engine}}
    else:
        opts["num_cpus"] = settings.light_cpus
    return opts


def _check_feasible(ray, opts: dict) -> None:
    """A task no node could ever run would wait for ever: say so instead."""
    nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
    for key, name in (("num_cpus", "CPU"), ("num_gpus", "GPU")):
        need = opts.get(key, 0)
        if need and not any(r.get(name, 0) >= need for r in nodes):
            raise DualgaitInputError(None, f"--ray: each task needs {need:g} {name}, which no node of "
                                     f"the cluster has ({len(nodes)} nodes)")


def _node() -> str:
    import ray

    ctx = ray.get_runtime_context()
    return ctx.get_node_id()


def _sees(probe: str, token: str) -> bool:
    try:
        return Path(probe).read_text() == token
    except OSError:
        return False


def _render_remote(task: ShardTask, probe: str, token: str) -> tuple[str | None, str, str]:
    """On a worker: (sha256 or None when the folder is not visible, node id, node address)."""
    import ray

    where = ray.util.get_node_ip_address()
    if not _sees(probe, token):
        return None, _node(), where
    return render_shard_file(task), _node(), where


@contextmanager
def _probe(folder: Path) -> Iterator[tuple[str, str]]:
    """A file only this job writes into ``folder``: a node that reads it back sees the folder."""
    from dualgait.render.io import atomic_write_text

    token = secrets.token_hex(16)
    path = folder / f".dualgait-probe-{token}"
    atomic_write_text(path, token)
    try:
        yield str(path), token
    finally:
        path.unlink(missing_ok=True)


def _results(ray, refs: dict, describe: Callable[[Any], str]) -> Iterator[tuple[Any, Any]]:
    """(item, value) for each finished task, as they finish; a failed task cancels the rest."""
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayError as err:
                    cause = getattr(err, "cause", None) or err
                    text = str(cause).strip().splitlines()
                    raise DualgaitInputError(describe(refs[ref]), "failed on the cluster: "
                                             f"{text[-1] if text else type(cause).__name__}") from None
                yield refs[ref], value
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


class RayShardRunner:
    """A :data:`render.dataset.ShardRunner` that renders each shard as one Ray task.

    Use it inside :func:`connected`. Attributes after a run: ``nodes_`` maps each
    rendered shard's file name to the id of the node that rendered it, ``addresses_``
    node ids to their IP addresses.
    """

    def __init__(self, settings: ClusterSettings = ClusterSettings()):
        self.settings = settings

    def __call__(self, tasks: Sequence[ShardTask]) -> Iterator[tuple[ShardTask, str, str]]:
        ray = import_ray()
        self.nodes_: dict[str, str] = {}
        self.addresses_: dict[str, str] = {}
        if not tasks:
            return
        opts = shard_options(tasks[0].config.backend, ray.cluster_resources(), self.settings)
        _check_feasible(ray, opts)
        remote = ray.remote(_render_remote).options(**opts)
        folder = Path(os.path.abspath(tasks[0].path)).parent
        with _probe(folder) as (probe, token):
            refs = {remote.remote(_absolute(t), probe, token): t for t in tasks}
            for task, (digest, node, where) in _results(ray, refs, lambda t: t.path):
                if digest is None:
                    raise DualgaitInputError(folder, f"not visible from the node at {where}: "
                                             f"{SHARED_FOLDER}")
                self.nodes_[task.name] = node
                self.addresses_[node] = where
                yield task, digest, node


def _absolute(task: ShardTask) -> ShardTask:
    """The task with absolute paths: a worker's current folder is not the driver's."""
    from dataclasses import replace

    return replace(task, motion=os.path.abspath(task.motion), character=os.path.abspath(task.character),
                   bone_map=os.path.abspath(task.bone_map) if task.bone_map else None,
                   path=os.path.abspath(task.path))


def run_on_cluster(fn: Callable, items: Sequence, settings: ClusterSettings, folder: Path,
                   describe: Callable[[Any], str] = str) -> Iterator[tuple[Any, Any, str]]:
    """``fn(item)`` for each item as a Ray task; yield (item, value, node id) as each finishes.

    ``folder`` is where the tasks write: every node must see it. A task that
    raises is a value here only if ``fn`` catches it itself; a task Ray gives up
    on fails the whole run.
    """
    ray = import_ray()
    opts = {"num_cpus": settings.light_cpus, "max_retries": settings.max_retries}
    _check_feasible(ray, opts)
    remote = ray.remote(_call_remote).options(**opts)
    folder = Path(os.path.abspath(folder))
    with _probe(folder) as (probe, token):
        refs = {remote.remote(fn, item, probe, token): item for item in items}
        for item, (seen, value, node, where) in _results(ray, refs, describe):
            if not seen:
                raise DualgaitInputError(folder, f"not visible from the node at {where}: {SHARED_FOLDER}")
            yield item, value, node


def _call_remote(fn: Callable, item, probe: str, token: str) -> tuple[bool, Any, str, str]:
    import ray

    where = ray.util.get_node_ip_address()
    if not _sees(probe, token):
        return False, None, _node(), where
    return True, fn(item), _node(), where
