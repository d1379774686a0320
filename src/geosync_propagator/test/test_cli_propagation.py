"""``geosync convert`` / ``geosync propagate`` run in-process through ``main(argv)``."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
from propagator_support import TABLE1_KEPLERIAN

from geosync_propagator.cli_propagation import main

EPOCH = "2005-07-02T00:00:00Z"


def _convert(capsys, from_set, to_set, values, mu="egm96"):
    assert main(["convert", "--epoch", EPOCH, "--from", from_set, "--to", to_set,
                 "--mu", mu, "--values", *map(repr, values)]) == 0  # fmt: skip
    return json.loads(capsys.readouterr().out)


def test_convert_json_round_trip(capsys):
    kep = TABLE1_KEPLERIAN.tolist()
    hyb = _convert(capsys, "keplerian", "hybrid", kep)
    assert set(hyb) == {"epoch", "set", "mu", "lambda", "delta_a", "ex", "ey", "q1", "q2"}
    values = [hyb[k] for k in ("lambda", "delta_a", "ex", "ey", "q1", "q2")]
    back = _convert(capsys, "hybrid", "keplerian", values)
    got = [back[k] for k in ("a", "e", "i", "raan", "argp", "mean_anomaly")]
    assert abs(got[0] - kep[0]) < 1e-6
    for a, b in zip(got[1:], kep[1:], strict=True):
        assert abs(math.remainder(a - b, 2 * math.pi)) < 1e-9
    cart = _convert(capsys, "keplerian", "cartesian", kep, mu="paper")
    assert cart["mu"] == 3.986004400e14 and set(cart) >= {"x", "vz"}


def test_convert_reports_bad_state(capsys):
    assert main(["convert", "--epoch", EPOCH, "--from", "keplerian", "--to", "hybrid",
                 "--values", "4.2e7", "0.1", "2.5", "0", "0", "0"]) == 2  # fmt: skip
    assert "retrograde" in capsys.readouterr().err


def test_propagate_writes_csv(tmp_path):
    out = tmp_path / "eph.csv"
    argv = ["propagate", "--epoch", EPOCH, "--from", "keplerian",
            "--values", *map(repr, TABLE1_KEPLERIAN.tolist()), "--model", "hybrid",
            "--step", "600",
            "--span", "3600", "--output-step", "1200", "--forces", "twobody,gravity4x4",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    with open(out) as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t", "x", "y", "z", "vx", "vy", "vz"]
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(data[:, 0], [0.0, 1200.0, 2400.0, 3600.0])
    assert np.all(np.abs(np.linalg.norm(data[:, 1:4], axis=1) / 42_164e3 - 1) < 1e-3)
