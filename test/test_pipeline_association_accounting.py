"""The end-to-end count of `geosync pipeline` with the association node in the graph.

Each equation of :mod:`geosync_bringup.pipeline_accounting` is broken once and must make
the run count as lost, naming it; the complete count (with tracklets forwarded as MATCHED),
and tracklets held while the node waits for a catalogue, must not.
"""

from __future__ import annotations

from types import SimpleNamespace

from geosync_bringup.pipeline_accounting import Account, AssociationAccount

#: 10 tracklets of 6 observations: 6 assigned, 2 new (one of them later MATCHED and
#: forwarded), 1 ambiguous, 1 rejected, plus 5 singles.
NODE = {"received": "10", "assigned": "6", "new": "2", "matched": "1", "ambiguous": "1",
        "rejected_too_few_observations": "1", "failed_tracklets": "0", "pending": "0",
        "waiting_for_catalogue": "0", "catalogue_objects": "3", "last_batch_s": "0.25"}


def _decision(decision: str, k: int) -> SimpleNamespace:
    return SimpleNamespace(decision=decision, site_id="OGS", tracklet_id=f"OGS-{k}")


DECISIONS = [_decision(d, k) for k, d in enumerate(["ASSIGNED"] * 6
                                                   + ["NEW", "NEW", "AMBIGUOUS"])]
#: A NEW tracklet's second decision is not a first decision (it is not counted again).
LATER = [_decision("MATCHED", 6), _decision("CLUTTER", 7)]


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
        "6 assigned, 1 matched (42 observations forwarded), 2 new, 1 ambiguous, 1 rejected "
        "(too_few_observations 1), 0 failed, 0 pending; 18 observations held or rejected; "
        "none lost")


def test_a_repeated_first_decision_is_heard_once():
    # the same tracklet's ASSIGNED heard twice counts once: one first decision is missing
    repeated = [*DECISIONS[:-1], DECISIONS[0], *LATER]
    assert any("8 of 9 decisions heard" in p for p in _account(decisions=repeated).problems())


def test_tracklets_held_while_waiting_for_a_catalogue_are_not_lost():
    node = {**NODE, "assigned": "0", "new": "0", "matched": "0", "ambiguous": "0",
            "pending": "9", "waiting_for_catalogue": "1", "catalogue_objects": "0"}
    held = dict(forwarded=(0, 0), decisions=[],
                tracklets={"/shard0/estimator": 0, "/shard1/estimator": 0},
                received={"/shard0/estimator": 5, "/shard1/estimator": 5})
    account = _account(node, **held)
    assert not account.lost, account.problems()
    # the same tracklets still pending once the node no longer waits (catalogue_wait over,
    # or a catalogue came): not decided, lost
    assert _account({**node, "waiting_for_catalogue": "0"}, **held).lost


def test_each_broken_equation_is_a_loss():
    broken = {  # what is broken -> the problem named
        "received 9 of 10 tracklets": _account(
            {**NODE, "received": "9", "new": "1", "matched": "0"}, forwarded=(6, 36),
            decisions=DECISIONS[:6] + DECISIONS[7:],
            tracklets={"/shard0/estimator": 6, "/shard1/estimator": 6},
            received={"/shard0/estimator": 41, "/shard1/estimator": 41}),
        "decisions (11) do not add up": _account(
            {**NODE, "new": "3"}, decisions=[*DECISIONS, _decision("NEW", 10)]),
        # the supervisor missed one: its observations are missing from the expected too
        "6 forwarded tracklets heard, 7 assigned or matched": _account(forwarded=(6, 36)),
        "/shard1/estimator received 6 of 7 forwarded tracklets": _account(
            tracklets={"/shard0/estimator": 7, "/shard1/estimator": 6}),
        "/shard1/estimator received 41 of 47 observations": _account(
            received={"/shard0/estimator": 47, "/shard1/estimator": 41}),
        "8 of 9 decisions heard": _account(decisions=DECISIONS[1:] + LATER),
        "3 tracklets still pending": _account({**NODE, "received": "13", "pending": "3"},
                                              decisions=DECISIONS + LATER),
    }
    for problem, account in broken.items():
        assert any(problem in found for found in account.problems()), (problem,
                                                                       account.problems())
        assert "LOST: " in account.describe()
    unpublished = _account()
    unpublished.published = 60  # the source stopped short
    assert unpublished.lost
