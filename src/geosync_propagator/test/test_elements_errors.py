"""ElementError and its subclasses survive pickling (a worker process sends them back).

``Exception.__reduce__`` rebuilds an exception from ``args``, here the formatted message
alone, which the three-argument constructor refuses: ``ElementError.__reduce__`` passes the
constructor's arguments instead. Checked on errors raised by the real conversions.
"""

from __future__ import annotations

import copy
import math
import pickle

import pytest

from geosync_propagator.core.constants import A_GEO
from geosync_propagator.core.elements import (
    ElementError,
    RetrogradeOrbitError,
    UnboundOrbitError,
    hub_from_keplerian,
    hub_from_synchronous,
)


def _raised(function, *args) -> ElementError:
    with pytest.raises(ElementError) as caught:
        function(*args)
    return caught.value


ERRORS = {
    "unbound": lambda: _raised(hub_from_keplerian, (A_GEO, 1.5, 0.1, 0.0, 0.0, 0.0)),
    "retrograde": lambda: _raised(hub_from_synchronous, (0.0, 0.0, 0.0, 0.0, 3.0, 0.0), 0.0),
    "inclination": lambda: _raised(hub_from_keplerian, (A_GEO, 0.1, 4.0, 0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("case", list(ERRORS))
@pytest.mark.parametrize("round_trip", [lambda e: pickle.loads(pickle.dumps(e)), copy.copy],
                         ids=["pickle", "copy"])
def test_an_element_error_round_trips_with_its_type_message_and_fields(case, round_trip):
    error = ERRORS[case]()
    error.add_note("raised in a worker")
    again = round_trip(error)
    assert type(again) is type(error)
    assert str(again) == str(error)
    assert (again.name, again.value, again.reason) == (error.name, error.value, error.reason)
    assert again.__notes__ == ["raised in a worker"]


def test_the_subclasses_are_the_errors_raised():
    # the cases above cover every class: a new subclass would need its own case
    assert {type(make()) for make in ERRORS.values()} == {
        UnboundOrbitError, RetrogradeOrbitError, ElementError}


def test_a_nan_value_round_trips():
    again = pickle.loads(pickle.dumps(UnboundOrbitError("e", math.nan, "not a number")))
    assert math.isnan(again.value) and str(again) == "e = nan: not a number"
