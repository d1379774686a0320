"""The end-to-end count of `geosync pipeline` with the association node in the graph.

Each equation of :mod:`geosync_bringup.pipeline_accounting` is broken once and must make
the run count as lost, naming it; the complete count, and tracklets held for want of any
catalogue, must not.
"""

from __future__ import annotations

from types import SimpleNamespace

from geosync_bringup.pipeline_accounting import Account, AssociationAccount

#: 10 tracklets of 6 observations: 7 assigned, 1 new, 1 ambiguous, 1 rejected, plus 5 singles.
NODE = {"received": "10", "assigned": "7", "new": "1", "ambiguous": "1",
        "rejected_too_few_observations": "1", "failed_tracklets": "0", "pending": "0",
        "catalogue_objects": "3", "last_batch_s": "0.25"}
DECISIONS = [SimpleNamespace(decision=d) for d in ["ASSIGNED"] * 7 + ["NEW", "AMBIGUOUS"]]
#: A NEW tracklet's second decision is not a first decision (it is not counted again).
LATER = [SimpleNamespace(decision="CLUTTER")]


def _account(node=None, forwarded=(7, 42), decisions=DECISIONS + LATER,
             tracklets=None, received=None) -> Account:
    association = AssociationAccount.of(10, 5, node or NODE, forwarded, decisions,
                                        tracklets or {"/shard0/estimator": 7,
                                                      "/shard1/estimator": 7})
    return Account(65, 65, True, received or {"/shard0/estimator": 47,
                                              "/shard1/estimator": 47}, association)


def test_the_complete_count_loses_nothing():
    account = _account()
    assert not account.lost, account.problems()
    assert account.describe().endswith(
        "7 assigned (42 observations forwarded), 1 new, 1 ambiguous, 1 rejected "
        "(too_few_observations 1), 0 failed, 0 pending; 18 observations held or rejected; "
        "none lost")


def test_tracklets_held_without_any_catalogue_are_not_lost():
    node = {**NODE, "assigned": "0", "new": "0", "ambiguous": "0", "pending": "9",
            "catalogue_objects": "0"}
    account = _account(node, (0, 0), [], {"/shard0/estimator": 0, "/shard1/estimator": 0},
                       {"/shard0/estimator": 5, "/shard1/estimator": 5})
    assert not account.lost, account.problems()
    # the same tracklets still pending while there is a catalogue: not decided, lost
    assert _account({**node, "catalogue_objects": "3"}, (0, 0), [],
                    {"/shard0/estimator": 0, "/shard1/estimator": 0},
                    {"/shard0/estimator": 5, "/shard1/estimator": 5}).lost


def test_each_broken_equation_is_a_loss():
    broken = {  # what is broken -> the problem named
        "received 9 of 10 tracklets": _account(
            {**NODE, "received": "9", "new": "0"},
            decisions=[d for d in DECISIONS if d.decision != "NEW"]),
        "decisions (11) do not add up": _account(
            {**NODE, "new": "2"}, decisions=[*DECISIONS, SimpleNamespace(decision="NEW")]),
        # the supervisor missed one: its observations are missing from the expected too
        "6 forwarded tracklets heard, 7 assigned": _account(forwarded=(6, 36)),
        "/shard1/estimator received 6 of 7 forwarded tracklets": _account(
            tracklets={"/shard0/estimator": 7, "/shard1/estimator": 6}),
        "/shard1/estimator received 41 of 47 observations": _account(
            received={"/shard0/estimator": 47, "/shard1/estimator": 41}),
        "8 of 9 decisions heard": _account(decisions=DECISIONS[1:] + LATER),
    }
    for problem, account in broken.items():
        assert any(problem in found for found in account.problems()), (problem,
                                                                       account.problems())
        assert "LOST: " in account.describe()
    unpublished = _account()
    unpublished.published = 60  # the source stopped short
    assert unpublished.lost
