"""Wall time per batch fit (hybrid / Cartesian) vs one propagation of the same span.

Usage: python bench/bench_fit.py [FORCES]   (default "twobody"; the paper's case is
"gravity4x4,sun,moon,srp"). Zero-noise TDRS 8 / AMOS scenario, ~320 observations.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from geosync_estimator.core.batch import BatchSettings, fit_batch, force_cache_size
from geosync_estimator.core.measurements import ARCSEC, Observations
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.ephemeris import propagate_states
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.integrators import propagate
from geosync_propagator.core.observation import Site, predict_azel
from geosync_propagator.core.timescales import Epoch

SPEC = sys.argv[1] if len(sys.argv) > 1 else "twobody"
EPOCH = Epoch.from_utc_iso("2005-07-02T00:00:00")
KEPLER = (42_163_920.3, 0.00027562, math.radians(2.6491), math.radians(263.9230),
          math.radians(189.3889), math.radians(12.5343))
SITE = Site.from_degrees(20.7083, -156.2567, 3058.0)
night = np.arange(6 * 3600.0, 14 * 3600.0 + 1.0, 180.0)
times = np.concatenate([night, 86_400.0 + night])


def force_model() -> ForceModel:
    return ForceModel.from_spec(EPOCH, SPEC, mass=1733.4973, area=65.65, cr=1.38251,
                                cache_size=force_cache_size(2 * 86_400.0))


sim_force = force_model()
truth = convert(np.array(KEPLER), "keplerian", "cartesian", mu=sim_force.mu)
cowell = make_model("cartesian", SiderealClock(0.0), sim_force.mu)
epochs = [EPOCH + t for t in times]
pred = predict_azel(SITE, epochs, lambda eps, off: propagate_states(
    cowell, sim_force, truth, np.array([e - EPOCH for e in eps]) + off))
obs = Observations.build(epochs, pred.azimuth, pred.elevation, 2 * ARCSEC, 2 * ARCSEC, SITE)
start = truth + np.array([2000.0, -1500.0, 1000.0, 0.1, -0.1, 0.05])
grid = np.arange(0.0, times.max() + 61.0, 60.0)
print(f"forces {SPEC}, {len(obs)} observations, span {times.max() / 3600:.1f} h")
for method in ("hybrid", "cartesian"):
    model = make_model(method, SiderealClock(0.0), sim_force.mu)
    fresh = force_model()
    t0 = time.perf_counter()
    propagate(model, fresh, truth, grid)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    propagate(model, fresh, truth, grid)
    warm = time.perf_counter() - t0
    for stm in ("two-body", "full"):
        res = fit_batch(obs, method, force_model(), EPOCH, start, BatchSettings(stm=stm))
        err = np.linalg.norm(res.cartesian[:3] - truth[:3])
        print(f"{method:9s} stm={stm:8s} {res.status_name} it={res.iterations} "
              f"fit={res.fit_seconds:6.2f} s  1 prop cold/warm={cold:5.2f}/{warm:5.2f} s  "
              f"ratio fit/cold={res.fit_seconds / cold:5.2f}  |dr|={err:.2e} m")
