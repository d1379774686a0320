"""Repository-wide pytest set-up: isolate every test run's ROS 2 traffic.

Before anything imports rclpy, each pytest run claims a ROS domain id that no other run on
this machine holds (an exclusive lock file per id) and in which no DDS participant is
alive (:func:`_has_participants`), restricts discovery to localhost, uses
UDP only (Fast DDS shared-memory segments would outlive a killed process) and logs to a
temporary directory. Subprocesses started by the tests inherit all of it. Tests that build
a graph (``ros_context``, ``ros_domain``) get a further domain of their own for their
duration, so one test's processes never meet the next test's.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import socket
import tempfile
from pathlib import Path

import pytest

_LOCK_DIR = Path(tempfile.gettempdir()) / "geosync-ros-domains"
_DOMAIN_IDS = range(1, 200)
#: With discovery LOCALHOST, rmw_fastrtps announces itself only to these first participant
#: slots of a domain (unicast to 127.0.0.1; no multicast).
_DISCOVERY_SLOTS = 32


def _has_participants(domain_id: int) -> bool:
    """Return whether a DDS participant on this host holds a discovery port of ``domain_id``.

    Fast DDS binds the metatraffic unicast port 7410 + 250 d + 2 p for participant slot p of
    domain d. A participant that outlived its test (a node still referenced after its test,
    an orphaned child) keeps its slot; 32 of them leave every new node of the domain deaf to
    the others, so a domain with any is never claimed.
    """
    for slot in range(_DISCOVERY_SLOTS):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(("0.0.0.0", 7410 + 250 * domain_id + 2 * slot))
            except OSError:
                return True
    return False


def _claim_domain_id() -> tuple[int, object]:
    """Return a domain id and the open lock file that reserves it for this process."""
    _LOCK_DIR.mkdir(exist_ok=True)
    for domain_id in _DOMAIN_IDS:
        handle = open(_LOCK_DIR / f"{domain_id}.lock", "w")  # noqa: SIM115 - held for the run
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        if _has_participants(domain_id):
            handle.close()
            continue
        return domain_id, handle
    raise RuntimeError(f"no free ROS domain id in {_DOMAIN_IDS}")


_DOMAIN_ID, _DOMAIN_LOCK = _claim_domain_id()
atexit.register(_DOMAIN_LOCK.close)
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
os.environ["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="geosync-roslog-")
os.environ.pop("ROS_LOCALHOST_ONLY", None)


def pytest_report_header() -> str:
    """Name the isolation settings in pytest's header."""
    return (f"ROS_DOMAIN_ID={_DOMAIN_ID}, discovery LOCALHOST, UDPv4, "
            f"ROS_LOG_DIR={os.environ['ROS_LOG_DIR']}")


@pytest.fixture
def ros_domain(monkeypatch):
    """Give one test a ROS domain of its own (set in ``os.environ``, so children inherit it).

    Nodes of an earlier test that are still shutting down, and their latched samples, then
    cannot reach this test's graph.
    """
    domain_id, lock = _claim_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    yield domain_id
    lock.close()


@pytest.fixture
def second_ros_domain(ros_domain):
    """Give one test a second domain of its own, for a second graph beside ``ros_domain``'s.

    Not set in ``os.environ``: pass it to that graph's processes.
    """
    domain_id, lock = _claim_domain_id()
    yield domain_id
    lock.close()


@pytest.fixture
def ros_context(ros_domain):
    """Yield a fresh rclpy context (in the test's own domain); shut it down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)
