"""The numeric cores never import rclpy or any message package (STYLE.md, section 1)."""

from __future__ import annotations

import subprocess
import sys

import pytest

CORES = ("geosync_propagator.core", "geosync_estimator.core", "geosync_sim_sensor.core")

_CHECK = """
import importlib, pkgutil, sys
core = importlib.import_module({core!r})
for info in pkgutil.walk_packages(core.__path__, core.__name__ + "."):
    importlib.import_module(info.name)
bad = sorted(m for m in sys.modules
             if m.split(".")[0] == "rclpy" or m.split(".")[0].endswith("_msgs")
             or m.split(".")[0].endswith("_interfaces"))
print(",".join(bad))
"""


@pytest.mark.parametrize("core", CORES)
def test_core_imports_no_ros(core):
    result = subprocess.run([sys.executable, "-c", _CHECK.format(core=core)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "", f"{core} pulls in {result.stdout.strip()}"
