"""The Ray cluster scenarios of ``tests/cluster_scenarios.py``, in a network of their own.

Ray binds its servers to the node's address, and a node started with ``--node-ip-address
127.0.0.1`` still takes the machine's outward address when it has one. So the scenarios run in
a new network namespace (``unshare --net``) whose only interface is loopback: every address
Ray picks there is 127.0.0.1, and nothing of the cluster is reachable from, or reaches, any
other host. Needs root (or user namespaces); CI sets DUALGAIT_REQUIRE_NETNS=1.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="the cluster extra (pip install 'dualgait[cluster]')")

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = 8  # tests in cluster_scenarios.py


def _private_network() -> list[str]:
    """The command prefix that runs a shell in a new network namespace with loopback up."""
    why = None
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        why = "unshare or ip (util-linux, iproute2) not installed"
    else:
        probe = subprocess.run(["unshare", "--net", "sh", "-c", "ip link set lo up"], capture_output=True,
                               text=True, timeout=30)
        if probe.returncode != 0:
            why = f"no new network namespace here ({probe.stderr.strip() or probe.returncode})"
    if why:
        if os.environ.get("DUALGAIT_REQUIRE_NETNS") == "1":
            pytest.fail(f"a private network namespace is required here but: {why}")
        pytest.skip(why)
    return ["unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


def test_cluster_scenarios_in_a_private_loopback_network():
    cmd = _private_network() + [sys.executable, "-m", "pytest", "tests/cluster_scenarios.py", "-q",
                                "-p", "no:cacheprovider", "-o", "addopts="]
    run = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1200)
    tail = "\n".join((run.stdout + run.stderr).splitlines()[-40:])
    assert run.returncode == 0, tail
    assert re.search(rf"\b{SCENARIOS} passed\b", run.stdout), tail
