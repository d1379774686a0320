"""Two Linux network namespaces joined by a veth pair, as two hosts of one DDS domain.

:func:`two_hosts` creates namespaces ``geosync-hosts-<pid>-<token>-<k>`` (unique per run, so
a namespace left behind by a killed run never clashes with the next; namespaces of runs
whose process is gone are removed first), each with its loopback up and ``eth0``, one end of
a veth pair created inside the namespaces (nothing is added to the caller's namespace),
at an address of the shipped profile's ``initialPeersList``
(``geosync_bringup/config/fastdds_peers.xml``). :class:`Host` runs commands inside a
namespace (``ip netns exec``) and reads its links and their counters.

Run as a script inside the first host (``ip netns exec NS python netns_support.py ...``),
this module is the test's observer: it starts ``geosync pipeline``'s graph of a bag with two
estimator shards, every node inside the host the test places it on, supervises it with
``geosync pipeline``'s own :class:`~geosync_bringup.cli_pipeline.Pipeline`, asks the
propagator for a prediction and writes what it saw as JSON (:func:`observe`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import secrets
import shutil
import socket
import struct
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geosync_bringup.cli_pipeline import (
    GraphSpec,
    Pipeline,
    PipelineError,
    config_file,
    ros_context,
    shutdown,
)

#: The shipped Fast DDS profile for several hosts (initial peers, no multicast, UDPv4 only).
PEERS_PROFILE = config_file("fastdds_peers.xml")
NAME_PREFIX = "geosync-hosts-"
INTERFACE = "eth0"
_PROFILES_NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def unavailable_reason() -> str | None:
    """Why network namespaces cannot be made here (not root, no ``ip netns``), or None."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    probe = f"{NAME_PREFIX}probe-{os.getpid()}-{secrets.token_hex(3)}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], check=True)
    return None


def profile_peers(profile: Path = PEERS_PROFILE) -> list[str]:
    """The IPv4 addresses of a Fast DDS profile's ``initialPeersList``, in file order."""
    root = ElementTree.parse(profile).getroot()
    path = f".//{_PROFILES_NS}initialPeersList//{_PROFILES_NS}address"
    return [element.text.strip() for element in root.iterfind(path) if element.text]


def peers_environment(profile: Path = PEERS_PROFILE) -> dict[str, str]:
    """``os.environ`` configured as a user configures several hosts.

    The profile decides discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``: rmw
    leaves the profile's initial peers alone) and transports (the conftest's UDPv4-only
    override and any ``ROS_STATIC_PEERS`` are dropped). ``ROS_DOMAIN_ID`` is kept.
    """
    env = dict(os.environ)
    for key in ("FASTDDS_BUILTIN_TRANSPORTS", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(key, None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


def _ip(*args: str) -> str:
    """Run ``ip ARGS``; return its stdout (raise with its stderr on failure)."""
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout


@dataclass(frozen=True)
class Host:
    """One network namespace standing for a host: ``address`` on ``eth0``, loopback up."""

    namespace: str
    address: str

    def command(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside this host (``ip netns exec``, which then executes ``argv``)."""
        return ["ip", "netns", "exec", self.namespace, *argv]

    @property
    def netns(self) -> str:
        """The namespace as ``/proc/<pid>/ns/net`` of a process inside it reads."""
        return f"net:[{os.stat(f'/run/netns/{self.namespace}').st_ino}]"

    def links(self) -> dict[str, dict[str, Any]]:
        """This host's network interfaces by name (``ip -s -j link``: flags, ``stats64``)."""
        return {link["ifname"]: link
                for link in json.loads(_ip("-n", self.namespace, "-s", "-j", "link", "show"))}

    def peer_namespaces(self) -> list[str]:
        """Names of the namespaces this host's interfaces lead to (``ip netns list-id``)."""
        return [entry.get("name", "")
                for entry in json.loads(_ip("-n", self.namespace, "-j", "netns", "list-id"))]


def namespace_names() -> list[str]:
    """Names of this machine's named network namespaces (``ip netns list``)."""
    return [entry["name"] for entry in json.loads(_ip("-j", "netns", "list") or "[]")]


def _remove_stale() -> None:
    """Delete ``two_hosts`` namespaces whose creating process no longer exists."""
    for name in namespace_names():
        if not name.startswith(NAME_PREFIX):
            continue
        pid = name[len(NAME_PREFIX):].split("-")[0]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


@contextlib.contextmanager
def two_hosts(addresses: Sequence[str], prefix_length: int = 24) -> Iterator[tuple[Host, Host]]:
    """Two namespaces joined by a veth pair at ``addresses`` (one subnet); always removed.

    Deleting a namespace destroys its end of the pair (and so the pair); processes still
    inside keep running, so stop them before leaving the block.
    """
    if len(addresses) != 2:
        raise ValueError(f"two_hosts needs two addresses, got {list(addresses)}")
    _remove_stale()
    token = f"{NAME_PREFIX}{os.getpid()}-{secrets.token_hex(3)}"
    hosts = (Host(f"{token}-0", addresses[0]), Host(f"{token}-1", addresses[1]))
    made: list[Host] = []
    try:
        for host in hosts:
            _ip("netns", "add", host.namespace)
            made.append(host)
        _ip("-n", hosts[0].namespace, "link", "add", INTERFACE, "type", "veth",
            "peer", "name", INTERFACE, "netns", hosts[1].namespace)
        for host in hosts:
            _ip("-n", host.namespace, "addr", "add", f"{host.address}/{prefix_length}",
                "dev", INTERFACE)
            _ip("-n", host.namespace, "link", "set", "lo", "up")
            _ip("-n", host.namespace, "link", "set", INTERFACE, "up")
        yield hosts
    finally:
        for host in made:
            subprocess.run(["ip", "netns", "del", host.namespace], capture_output=True)


# ---- the observer (run inside the first host) ----------------------------------------------
def _ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer ns (UTC POSIX, the stamps' convention)."""
    from rclpy.time import Time

    return Time.from_msg(stamp).nanoseconds


def _estimate_record(msg: Any) -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    return {"object_id": msg.object_id, "method": msg.method, "converged": msg.converged,
            "epoch_ns": _ns(msg.header.stamp), "window_start_ns": _ns(msg.window_start),
            "cdr_bytes": len(serialize_message(msg))}


def _predict(pipeline: Pipeline, records: list[Any], object_id: str, span_s: int,
             step_s: float) -> dict[str, Any]:
    """Ask the propagator for ``object_id`` from its latest estimate's epoch over ``span_s``."""
    from builtin_interfaces.msg import Time

    latest = [r.message for r in records if r.message.object_id == object_id]
    if not latest:
        return {"object_id": object_id, "success": False, "message": "no estimate received"}
    start = latest[-1].header.stamp
    stop = Time(sec=start.sec + span_s, nanosec=start.nanosec)
    response, latency = pipeline.supervisor.predict(object_id, start, stop, step_s)
    return {"object_id": object_id, "success": response.success, "message": response.message,
            "points": len(response.points), "latency_s": latency,
            "estimate_epoch_ns": _ns(response.estimate_epoch)}


def multicast_groups(pid: int | str) -> list[str]:
    """IPv4 multicast groups joined in the network namespace of process ``pid``.

    From ``/proc/<pid>/net/igmp`` (per namespace: every socket's memberships, on every
    interface; the kernel itself joins 224.0.0.1 on each multicast-capable one).
    """
    groups = []
    for line in Path(f"/proc/{pid}/net/igmp").read_text(encoding="ascii").splitlines():
        fields = line.split()
        if line.startswith("\t") and fields and len(fields[0]) == 8:  # a group line
            groups.append(socket.inet_ntoa(struct.pack("<I", int(fields[0], 16))))
    return groups


def shm_mappings(pid: int | str) -> int:
    """Fast DDS shared-memory segments (``/dev/shm/fastrtps_*``) mapped by process ``pid``."""
    maps = Path(f"/proc/{pid}/maps").read_text(encoding="utf-8", errors="replace")
    return sum("/dev/shm/fastrtps" in line for line in maps.splitlines())


def _netns_of_nodes(pipeline: Pipeline, timeout_s: float = 30.0) -> dict[str, str]:
    """Each node's ``/proc/<pid>/ns/net`` once ``ip netns exec`` has executed the node.

    ``exited`` for a node that ended before it could be read (none should: the source waits
    for its subscribers, the others run until stopped).
    """
    ip = os.path.realpath(shutil.which("ip") or "ip")
    found: dict[str, str] = {}
    deadline = time.monotonic() + timeout_s
    for name, child in pipeline.processes.items():
        proc = Path(f"/proc/{child.pid}")
        while os.path.realpath(proc / "exe") == ip and time.monotonic() < deadline:
            time.sleep(0.01)
        try:
            found[name] = os.readlink(proc / "ns" / "net")
        except FileNotFoundError:  # gone, or a zombie
            found[name] = "exited"
    return found


def observe(args: argparse.Namespace) -> dict[str, Any]:
    """Run the placed graph of ``args.bag`` to its last fit; return what was seen."""
    prefixes = {name: json.loads(value) for name, value in args.place}
    spec = GraphSpec(args.params, bag=args.bag, rate=0.0, shards=2)
    started = time.monotonic()
    context = ros_context()
    try:
        with Pipeline(spec, context, args.out / "logs", prefixes=prefixes) as pipeline:
            netns = _netns_of_nodes(pipeline)
            try:
                records = pipeline.run(args.timeout)
            except PipelineError as error:
                return {"error": str(error)}
            run_s = time.monotonic() - started
            running = {"observer": os.getpid(), **{
                name: child.pid for name, child in pipeline.processes.items()
                if child.process.poll() is None}}
            multicast = {name: multicast_groups(pid) for name, pid in running.items()}
            shm = {name: shm_mappings(pid) for name, pid in running.items()}
            account = pipeline.account()
            prediction = _predict(pipeline, records, args.predict, args.span, args.step)
    finally:
        shutdown(context)
    return {"run_s": run_s, "observer_netns": os.readlink("/proc/self/ns/net"),
            "netns": netns, "multicast": multicast, "shm": shm, "prediction": prediction,
            "account": {"total": account.total, "published": account.published,
                        "acknowledged": account.acknowledged, "received": account.received,
                        "lost": account.lost},
            "estimates": [_estimate_record(r.message) for r in records]}


def main(argv: Sequence[str] | None = None) -> int:
    """``netns_support.py --params P --bag B --out DIR --place NAME PREFIX_JSON ...``."""
    parser = argparse.ArgumentParser(description=observe.__doc__)
    parser.add_argument("--params", type=Path, required=True)
    parser.add_argument("--bag", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True, help="DIR/result.json, DIR/logs")
    parser.add_argument("--place", nargs=2, action="append", required=True,
                        metavar=("NODE", "PREFIX_JSON"), help="argv prefix of a node")
    parser.add_argument("--predict", required=True, help="object id to predict")
    parser.add_argument("--span", type=int, default=21600, help="s, prediction span")
    parser.add_argument("--step", type=float, default=600.0, help="s, prediction step")
    parser.add_argument("--timeout", type=float, default=150.0, help="s, whole run")
    args = parser.parse_args(argv)
    result = observe(args)
    (args.out / "result.json").write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0 if "error" not in result else 2


if __name__ == "__main__":
    sys.exit(main())
