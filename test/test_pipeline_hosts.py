"""Two hosts, one DDS domain: the catalogue split over estimator shards on different hosts.

Two Linux network namespaces joined by a veth pair stand for two hosts (10.77.0.1 and
10.77.0.2, the addresses of the shipped ``config/fastdds_peers.xml``). Every process uses
that profile as a user on real hosts would (``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``,
``FASTRTPS_DEFAULT_PROFILES_FILE``): discovery by initial peers only, no multicast, UDPv4
only. The first host runs the bag player, the propagator, estimator shard 0/2 and the
supervision (``geosync pipeline``'s :class:`Pipeline`, see :mod:`netns_support`); the second
runs estimator shard 1/2 alone. Asserted: every object estimated exactly once per window
across both shards, each by its own shard; the propagator on the first host predicts an
object fitted on the second; every node ran inside its host; while they ran no multicast
group was joined and no Fast DDS shared-memory segment mapped (both fail with Fast DDS's
defaults); the hosts have no interface but their loopback and the veth, and the veth
carried at least every byte the second host needed (the bag's messages in, shard 1's
estimates out).
"""

from __future__ import annotations

import json
import subprocess
import sys
import zlib
from collections import Counter
from pathlib import Path

import pytest
import yaml
from flood_support import FIT, NIGHT_GAP_S, nights_by_object
from geosync_bringup.cli_pipeline import GraphSpec, graph_commands
from netns_support import (
    INTERFACE,
    NAME_PREFIX,
    PEERS_PROFILE,
    namespace_names,
    peers_environment,
    profile_peers,
    two_hosts,
    unavailable_reason,
)
from pipeline_support import DATA_DIR, pipeline_params

from geosync_propagator.graph import NodeProcess
from geosync_sim_sensor.core.bag_io.reader import read_bag
from geosync_sim_sensor.core.bag_io.writer import write_bag
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

SCENARIO = DATA_DIR / "geo_cluster_scenario.yaml"
#: Windows as nights_by_object counts them: a night ends after a silence of NIGHT_GAP_S, a
#: window is NIGHTS_PER_WINDOW nights sliding by one (pinned, whatever the defaults become).
NIGHTS_PER_WINDOW = 2
WINDOWS = {"window_mode": "silence", "night_gap": NIGHT_GAP_S,
           "nights_per_window": NIGHTS_PER_WINDOW}
#: Largest trailing padding of a CDR message: the bag's serialisation and Fast DDS's may
#: differ only in padding the payload to a multiple of 4 bytes.
CDR_PADDING = 3
PREDICTION_SPAN_S, PREDICTION_STEP_S = 21_600, 600.0  # 6 h at 10 min: 37 points


def _skip_without_namespaces() -> None:
    reason = unavailable_reason()
    if reason is not None:
        pytest.skip(f"two hosts need Linux network namespaces: {reason}")


@pytest.fixture
def hosts():
    """Two namespaces at the profile's peer addresses; removed whatever happens."""
    _skip_without_namespaces()
    with two_hosts(profile_peers()) as pair:
        yield pair


def test_the_peers_profile_is_valid_for_the_installed_fast_dds():
    """Fast DDS ignores an invalid profile with a log line; the schema names the fault."""
    from lxml import etree

    xsd = Path(sys.prefix) / "share" / "fastRTPS_profiles.xsd"  # shipped with Fast DDS
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    assert schema.validate(etree.parse(str(PEERS_PROFILE))), schema.error_log


def test_two_hosts_are_removed_whatever_happens_and_sweep_a_killed_runs_namespaces():
    _skip_without_namespaces()
    assert profile_peers() == ["10.77.0.1", "10.77.0.2"]  # the addresses the README names
    gone = subprocess.Popen(["true"])
    gone.wait()
    stale = f"{NAME_PREFIX}{gone.pid}-000000-0"  # as left by a run killed with SIGKILL
    subprocess.run(["ip", "netns", "add", stale], check=True)
    with pytest.raises(RuntimeError, match="inside"), two_hosts(profile_peers()) as pair:
        names = namespace_names()
        assert stale not in names and {h.namespace for h in pair} <= set(names)
        raise RuntimeError("a failure inside the block")
    assert not {h.namespace for h in pair} & set(namespace_names())


def _observe(first, second, params: Path, bag: Path, out: Path, predict: str) -> dict:
    """Run the observer (netns_support) in ``first``; shard 1 on ``second``, the rest on it."""
    names = graph_commands(GraphSpec(params, bag=bag, shards=2))
    place = []
    for name in names:
        host = second if name == "estimator_shard1" else first
        place += ["--place", name, json.dumps(host.command([]))]
    argv = first.command([sys.executable, str(Path(__file__).with_name("netns_support.py")),
                          "--params", str(params), "--bag", str(bag), "--out", str(out),
                          "--predict", predict, "--span", str(PREDICTION_SPAN_S),
                          "--step", str(PREDICTION_STEP_S), *place])
    out.mkdir()
    with (out / "observer.log").open("w", encoding="utf-8") as log, NodeProcess(
            argv, peers_environment(), stdout=log, stderr=subprocess.STDOUT) as observer:
        # generous: the run takes ~20 s; the observer gives up after its own 150 s
        code = observer.process.wait(240.0)
    written = out / "result.json"
    result = json.loads(written.read_text(encoding="utf-8")) if written.exists() else {}
    assert code == 0 and result and "error" not in result, (
        code, result, (out / "observer.log").read_text(encoding="utf-8"))
    return result


@pytest.mark.slow
def test_two_hosts_split_the_catalogue_and_estimate_every_object_once(tmp_path, ros_domain,
                                                                     hosts):
    first, second = hosts
    sim = simulate(scenario_from_dict(yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))))
    bag = write_bag(tmp_path / "bag", sim.observations, sim.sites)
    objects = sorted({obs.object_id for obs in sim.observations})
    shard_of = {i: zlib.crc32(i.encode()) % 2 for i in objects}
    assert sorted(set(shard_of.values())) == [0, 1]  # both hosts have objects to fit
    remote = min(i for i in objects if shard_of[i] == 1)
    # two-body fits at a 300 s step (the truth's dynamics; error bound in flood_support.FIT)
    params = pipeline_params(tmp_path / "params.yaml", estimator={**FIT, **WINDOWS},
                             propagator=FIT)
    out = tmp_path / "out"
    result = _observe(first, second, params, bag, out, remote)
    prediction = result["prediction"]
    print(f"two hosts: {len(result['estimates'])} estimates in {result['run_s']:.1f} s; "
          f"prediction of {remote} (fitted on {second.address}) in "
          f"{prediction.get('latency_s', float('nan')):.2f} s")

    # nothing lost: each shard (one per host) received every observation
    account = result["account"]
    assert not account["lost"], account
    assert account["received"] == {"/shard0/estimator": account["total"],
                                   "/shard1/estimator": account["total"]}, account
    _assert_each_window_estimated_once_by_its_shard(result["estimates"], sim, shard_of, out)

    # the propagator on the first host serves an object fitted on the second host
    latest = max(e["epoch_ns"] for e in result["estimates"] if e["object_id"] == remote)
    assert prediction["success"], prediction
    assert prediction["points"] == PREDICTION_SPAN_S // PREDICTION_STEP_S + 1, prediction
    assert prediction["estimate_epoch_ns"] == latest, prediction

    _assert_traffic_stayed_inside(result, first, second, bag, shard_of)


def _assert_each_window_estimated_once_by_its_shard(estimates: list[dict], sim,
                                                    shard_of: dict[str, int],
                                                    out: Path) -> None:
    """Every (object, window) exactly once across both hosts, converged, by its own shard."""
    windows = {i: n - NIGHTS_PER_WINDOW + 1 for i, n in nights_by_object(sim).items()}
    counts = Counter((e["object_id"], e["window_start_ns"]) for e in estimates)
    assert set(counts.values()) == {1}, counts
    assert Counter(i for i, _ in counts) == Counter(windows), counts
    assert all(e["converged"] for e in estimates), estimates
    for k in range(2):
        log = (out / "logs" / f"estimator_shard{k}.log").read_text(encoding="utf-8")
        assert {i for i in shard_of if f"{i}: window 1" in log} == {
            i for i, shard in shard_of.items() if shard == k}, log


def _assert_traffic_stayed_inside(result: dict, first, second, bag: Path,
                                  shard_of: dict[str, int]) -> None:
    """Nodes inside their hosts, no multicast, no shared memory, hosts joined by the veth only."""
    # every node ran inside its host, and so did the supervision
    assert result["observer_netns"] == first.netns
    assert result["netns"] == {"propagator": first.netns, "estimator_shard0": first.netns,
                               "estimator_shard1": second.netns, "source": first.netns}, (
        result["netns"])

    # discovery by the initial peers alone, data over UDP alone: while the nodes ran, no
    # multicast group was joined on either host but the all-hosts group every interface has
    # (Fast DDS's defaults join 239.255.0.1), and no process mapped a Fast DDS shared-memory
    # segment (/dev/shm is shared by all namespaces: shared memory would bypass the veth)
    assert set(result["multicast"]) == {"observer", "propagator", "estimator_shard0",
                                        "estimator_shard1"}, result["multicast"]
    assert all(set(groups) == {"224.0.0.1"} for groups in result["multicast"].values()), (
        result["multicast"])
    assert set(result["shm"].values()) == {0}, result["shm"]

    # each host has only its loopback and its end of the veth, which leads to the other host
    # (no route to this machine's namespace or its network)
    links = [first.links(), second.links()]
    assert [set(k) for k in links] == [{"lo", INTERFACE}] * 2, links
    assert first.peer_namespaces() == [second.namespace]
    # ... and the veth carried what shard 1 needed: the bag's messages in (every one of
    # them reached shard 1), its estimates out, each at least its CDR payload (headers and
    # discovery only add): what had to cross the link did
    into_second = sum(len(m.data) - CDR_PADDING for m in read_bag(bag).messages)
    from_second = sum(e["cdr_bytes"] - CDR_PADDING for e in result["estimates"]
                      if shard_of[e["object_id"]] == 1)
    received = [link[INTERFACE]["stats64"]["rx"]["bytes"] for link in links]
    print(f"veth bytes received: {received[0]} on {first.address}, {received[1]} on "
          f"{second.address} (>= {from_second}, >= {into_second}); profile {PEERS_PROFILE}")
    assert received[1] >= into_second and received[0] >= from_second, received
