"""Helpers for suite tests that run geosync code in child processes over real DDS."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from geosync_propagator.graph import NodeProcess

TEST_DIR = Path(__file__).resolve().parent


def start_helper(script: str) -> NodeProcess:
    """Start ``test/helpers/<script>`` in a child Python with this run's ROS environment."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TEST_DIR), env.get("PYTHONPATH")]))
    return NodeProcess([sys.executable, str(TEST_DIR / "helpers" / script)], env)


def spin_until(executor, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``executor`` until ``done()`` or the deadline; return ``done()``."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()
