"""A real two-node Ray cluster on this machine's loopback address, started and stopped by a test.

Each node is one ``ray start --block`` in its own session (process group); stopping
kills exactly those groups and the Ray processes they spawned, never anyone else's Ray.
A random token (Ray's token authentication) keeps other users' drivers out.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


class LoopbackCluster:
    """A head and a second worker node, each with ``cpus`` CPUs; the worker has resource ``worker2``."""

    def __init__(self, cpus: int = 1):
        self.cpus = cpus
        self.temp = Path(tempfile.mkdtemp(prefix="dgray", dir="/tmp"))  # short: unix socket paths
        self.port = free_port()
        self.address = f"{HOST}:{self.port}"
        self.env = dict(os.environ, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32),
                        RAY_USAGE_STATS_ENABLED="0", RAY_ADDRESS=self.address)
        self.nodes: list[subprocess.Popen] = []
        self.pids: set[int] = set()

    def _start(self, *args: str, log: str) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", "--block", "--node-ip-address", HOST,
               "--num-cpus", str(self.cpus), "--temp-dir", str(self.temp), "--disable-usage-stats", *args]
        proc = subprocess.Popen(cmd, env=self.env, start_new_session=True, stdin=subprocess.DEVNULL,
                                stdout=open(self.temp / log, "w"), stderr=subprocess.STDOUT)
        self.nodes.append(proc)
        return proc

    def start(self, timeout: float = 90.0) -> "LoopbackCluster":
        self._start("--head", "--port", str(self.port), "--include-dashboard=false", log="head.log")
        # the worker node waits for the head's GCS itself: start both, then wait once
        self._start("--address", self.address, "--resources", '{"worker2": 1}', log="worker.log")
        self._wait(2, timeout)
        return self

    def _wait(self, n: int, timeout: float) -> None:
        code = ("import ray, sys; ray.init(logging_level='ERROR'); "
                "sys.exit(0 if sum(x['Alive'] for x in ray.nodes()) >= %d else 1)") % n
        deadline = time.time() + timeout
        while time.time() < deadline:
            for proc in self.nodes:
                if proc.poll() is not None:
                    raise RuntimeError(f"ray start exited: {proc.args}; see {self.temp}")
            if subprocess.run([sys.executable, "-c", code], env=self.env, capture_output=True,
                              timeout=timeout).returncode == 0:
                return
            time.sleep(0.5)
        raise RuntimeError(f"{n} Ray nodes not up in {timeout} s; see {self.temp}")

    def processes(self):
        """Every live process our ``ray start`` commands spawned (raylets, GCS, workers ...)."""
        import psutil

        out = []
        for proc in self.nodes:
            try:
                p = psutil.Process(proc.pid)
                out += [p, *p.children(recursive=True)]
            except psutil.NoSuchProcess:
                pass
        for p in out:
            self.pids.add(p.pid)
        return out

    def raylet(self, node: int):
        """The raylet process of node ``node`` (0 head, 1 worker)."""
        import psutil

        kids = psutil.Process(self.nodes[node].pid).children(recursive=True)
        return next(p for p in kids if p.name() == "raylet")

    def stop(self) -> None:
        import psutil

        procs = self.processes()
        for proc in self.nodes:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        gone, alive = psutil.wait_procs(procs, timeout=3)
        for p in alive:  # Ray workers run in their own sessions: kill them by the pids we saw
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        psutil.wait_procs(alive, timeout=10)
        for proc in self.nodes:
            proc.wait(timeout=10)
        shutil.rmtree(self.temp, ignore_errors=True)  # the Ray session: logs, sockets
