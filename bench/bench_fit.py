"""Wall time per batch fit (hybrid / Cartesian x two-body / full STM) and an Orekit baseline.

Scenario: TDRS 8 (the paper's Table 1) seen from AMOS for two nights, one angle pair every
180 s (322 observations), 2" Gaussian noise (seed 3), truth from a 60 s RK5 Cowell
propagation with the chosen force model; every fit starts from the same start ~3 km /
0.2 m/s off the truth (seed 7) and uses a fresh force model (cold environment memo).

Printed per method: status, iterations, wall time of the fit, wall time of one propagation
(``one_propagation``: same model, step, span and force model, states at the observation
times; cold = fresh force model, as the fit starts; warm = memo filled, as its later
iterations), and the two goals:

(1) fit time <= (iterations + 1) x one propagation: ratio fit / ((iterations + 1) x prop)
    printed against the cold and the warm propagation, and against the fair baseline
    ``1 cold + iterations warm`` (the same iterations + 1 propagations, the first cold: a
    fit's first iteration fills the memo, the others find it filled). The goal is judged
    on the fair ratio: it compares the fit with the very propagations it has to run. The
    all-warm ratio (stricter: it charges the fit for computing the environment once) is
    printed beside it and sits at 0.94-1.04 for the two-body hybrid fit on this machine;
(2) a hybrid fit < 0.5 s.

Then Orekit 13's ``BatchLSEstimator`` (Levenberg-Marquardt; ``NumericalPropagatorBuilder``
with DormandPrince853 and the same force model; ``AngularAzEl`` from a ``GroundStation`` at
AMOS with the same sigmas; light time included, no aberration, as ours) on the same
measurements from the same start: its wall time and the difference between its solution
and ours. Orekit's Earth frame is ITRF (IERS 2010, its own EOP with tidal corrections),
ours IAU 2006/2000A from the IERS table: 6e-5 m over 2 days in propagation
(docs/propagation-study.md); its Sun/Moon are DE440, ours DE421.

Usage: ``.venv/bin/python bench/bench_fit.py [--forces SPEC] [--no-orekit]`` (default
SPEC "gravity4x4,sun,moon,srp", the paper's; about 1 minute with Orekit).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from geosync_estimator.core.batch import BatchSettings, FitResult, fit_batch, force_cache_size
from geosync_estimator.core.measurements import ARCSEC, Observations
from geosync_estimator.core.state_space import SPACES
from geosync_propagator.core.dynamics import SiderealClock, make_model
from geosync_propagator.core.elements import convert
from geosync_propagator.core.ephemeris import propagate_states
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site, predict_azel
from geosync_propagator.core.timescales import Epoch

EPOCH = Epoch.from_utc_iso("2005-07-02T00:00:00")
KEPLER = (42_163_920.3, 0.00027562, math.radians(2.6491), math.radians(263.9230),
          math.radians(189.3889), math.radians(12.5343))  # Table 1
SRP = {"mass": 1733.4973, "area": 65.65, "cr": 1.38251}
SITE = (20.7083, -156.2567, 3058.0)  # AMOS, deg, deg, m (WGS84)
NOISE_ARCSEC = 2.0
GOAL_HYBRID_FIT_S = 0.5
NIGHT = np.arange(6 * 3600.0, 14 * 3600.0 + 1.0, 180.0)
TIMES = np.concatenate([NIGHT, 86_400.0 + NIGHT])


def force_model(spec: str) -> ForceModel:
    return ForceModel.from_spec(EPOCH, spec, **SRP, cache_size=force_cache_size(2 * 86_400.0))


def scenario(spec: str) -> tuple[np.ndarray, Observations, np.ndarray]:
    """Truth (GCRF at EPOCH), noisy observations, start state."""
    force = force_model(spec)
    truth = convert(np.array(KEPLER), "keplerian", "cartesian", mu=force.mu)
    cowell = make_model("cartesian", SiderealClock(0.0), force.mu)
    epochs = [EPOCH + t for t in TIMES]
    site = Site.from_degrees(*SITE, "AMOS")
    pred = predict_azel(site, epochs, lambda eps, off: propagate_states(
        cowell, force, truth, np.array([e - EPOCH for e in eps]) + off))
    noise = np.random.default_rng(3).normal(0.0, NOISE_ARCSEC * ARCSEC, (2, TIMES.size))
    sigma = NOISE_ARCSEC * ARCSEC
    obs = Observations.build(epochs, pred.azimuth + noise[0], pred.elevation + noise[1],
                             sigma, sigma, site)  # fmt: skip
    rng = np.random.default_rng(7)
    start = truth + np.concatenate([rng.normal(0.0, 3000.0 / math.sqrt(3), 3),
                                    rng.normal(0.0, 0.2 / math.sqrt(3), 3)])  # fmt: skip
    return truth, obs, start


def one_propagation(spec: str, method: str, step: float, x0: np.ndarray) -> tuple[float, float]:
    """Wall time (cold, warm) of one propagation over the fit span, s.

    "One propagation" is what predicting the observations needs and what each fit
    iteration repeats without its STM: the state space's model (``method``) at the fit's
    step, the same force model and span, from the epoch to the last observation, as GCRF
    states at every observation time (``propagate_states``: fixed-step RK5 on the step
    grid, the nodes' accelerations, quintic Hermite interpolation). Cold: a fresh force
    model (empty environment memo), as a fit's first iteration; warm: the same call again
    (memo filled), as every later iteration.
    """
    force = force_model(spec)
    model = make_model(method, SiderealClock(0.0), force.mu)
    walls = []
    for _ in range(2):
        tic = time.perf_counter()
        propagate_states(model, force, x0, TIMES, step=step)
        walls.append(time.perf_counter() - tic)
    return walls[0], walls[1]


def ours(spec: str, truth, obs, start) -> dict[tuple[str, str], FitResult]:
    print(f"forces {spec}, {len(obs)} observations, {NOISE_ARCSEC:g}\" noise, span "
          f"{TIMES.max() / 3600:.1f} h; default steps: "
          + ", ".join(f"{n} {c.default_step:g} s" for n, c in SPACES.items()))
    print(" method    stm       status it  fit(s)  1 prop cold/warm(s)  goal1 ratio "
          "cold/fair/warm (judged: fair)  |dr| truth(m)")
    fits = {}
    for method in ("hybrid", "cartesian"):
        step = SPACES[method].default_step
        cold, warm = one_propagation(spec, method, step, truth)
        for stm in ("two-body", "full"):
            res = fit_batch(obs, method, force_model(spec), EPOCH, start, BatchSettings(stm=stm))
            fits[(method, stm)] = res
            goal_cold = res.fit_seconds / ((res.iterations + 1) * cold)
            goal_fair = res.fit_seconds / (cold + res.iterations * warm)
            goal_warm = res.fit_seconds / ((res.iterations + 1) * warm)
            goal = goal_fair  # judged (module docstring)
            err = np.linalg.norm(res.cartesian[:3] - truth[:3])
            print(f" {method:9s} {stm:8s}  {res.status_name:3s}   {res.iterations}  "
                  f"{res.fit_seconds:6.3f}  {cold:6.3f}/{warm:6.3f}        "
                  f"{goal_cold:5.2f}/{goal_fair:5.2f}/{goal_warm:5.2f} "
                  f"{'MET' if goal <= 1 else 'NOT MET':7s}              {err:7.2f}")
            sys.stdout.flush()
    hyb = fits[("hybrid", "two-body")].fit_seconds
    print(f"goal 2: hybrid two-body-STM fit {hyb:.3f} s, goal < {GOAL_HYBRID_FIT_S} s, ratio to "
          f"goal {hyb / GOAL_HYBRID_FIT_S:.2f} -> "
          f"{'MET' if hyb < GOAL_HYBRID_FIT_S else 'NOT MET'}")
    return fits


# --- Orekit ----------------------------------------------------------------------------------
def orekit_fit(spec: str, obs: Observations, start: np.ndarray, optimizer: str = "lm"):
    """Orekit BatchLSEstimator on ``obs`` from ``start``; (GCRF state, iterations, wall s)."""
    from bench_propagation import add_orekit_forces, start_orekit

    provider = start_orekit()
    from org.hipparchus.geometry.euclidean.threed import Vector3D
    from org.hipparchus.linear import QRDecomposer
    from org.hipparchus.optim.nonlinear.vector.leastsquares import (
        GaussNewtonOptimizer,
        LevenbergMarquardtOptimizer,
    )
    from org.orekit.bodies import GeodeticPoint, OneAxisEllipsoid
    from org.orekit.estimation.leastsquares import BatchLSEstimator
    from org.orekit.estimation.measurements import AngularAzEl, GroundStation, ObservableSatellite
    from org.orekit.frames import FramesFactory, TopocentricFrame
    from org.orekit.orbits import CartesianOrbit, PositionAngleType
    from org.orekit.propagation.conversion import (
        DormandPrince853IntegratorBuilder,
        NumericalPropagatorBuilder,
    )
    from org.orekit.time import AbsoluteDate, TimeScalesFactory
    from org.orekit.utils import Constants, IERSConventions, PVCoordinates


    utc = TimeScalesFactory.getUTC()
    gcrf = FramesFactory.getGCRF()
    itrf = FramesFactory.getITRF(IERSConventions.IERS_2010, False)
    date0 = AbsoluteDate(2005, 7, 2, 0, 0, 0.0, utc)
    orbit = CartesianOrbit(PVCoordinates(Vector3D(*start[:3].tolist()),
                                         Vector3D(*start[3:].tolist())),
                           gcrf, date0, provider.getMu())  # fmt: skip
    builder = NumericalPropagatorBuilder(
        orbit, DormandPrince853IntegratorBuilder(1e-3, 3600.0, 1e-3), PositionAngleType.TRUE,
        1.0)
    builder.setMass(SRP["mass"])
    tokens = {"gravity" if t.startswith("gravity") else t for t in spec.lower().split(",")}
    add_orekit_forces(builder, tokens, itrf, provider, SRP["area"], SRP["cr"])
    opt = (LevenbergMarquardtOptimizer() if optimizer == "lm"
           else GaussNewtonOptimizer(QRDecomposer(1e-11), False))  # fmt: skip
    estimator = BatchLSEstimator(opt, [builder])
    estimator.setParametersConvergenceThreshold(1e-3)
    estimator.setMaxIterations(25)
    estimator.setMaxEvaluations(40)
    wgs84 = OneAxisEllipsoid(Constants.WGS84_EARTH_EQUATORIAL_RADIUS,
                             Constants.WGS84_EARTH_FLATTENING, itrf)  # fmt: skip
    station = GroundStation(TopocentricFrame(
        wgs84, GeodeticPoint(math.radians(SITE[0]), math.radians(SITE[1]), SITE[2]), "AMOS"))
    sat = ObservableSatellite(0)
    for e, az, el, s_az, s_el in zip(obs.epochs, obs.azimuth, obs.elevation, obs.sigma_azimuth,
                                     obs.sigma_elevation, strict=True):  # fmt: skip
        estimator.addMeasurement(AngularAzEl(station, AbsoluteDate(e.utc_iso(9), utc),
                                             [float(az), float(el)],
                                             [float(s_az), float(s_el)], [1.0, 1.0], sat))
    tic = time.perf_counter()
    props = estimator.estimate()
    wall = time.perf_counter() - tic
    pv = props[0].getInitialState().getPVCoordinates(gcrf)
    p, v = pv.getPosition(), pv.getVelocity()
    state = np.array([p.getX(), p.getY(), p.getZ(), v.getX(), v.getY(), v.getZ()])
    return state, int(estimator.getIterationsCount()), wall


def orekit_section(spec: str, truth, obs, start, fits) -> None:
    print("\n== Orekit 13 BatchLSEstimator on the same measurements, same start ==")
    try:
        orekit_fit(spec, obs, start)  # JIT warm-up, not timed
    except Exception as error:  # noqa: BLE001 -- any Orekit failure: skip and say why
        print(f"Orekit skipped: {type(error).__name__}: {error}")
        return
    # Orekit edits no outliers: compare with our fits without k-sigma editing too.
    plain = {key: fit_batch(obs, key[0], force_model(spec), EPOCH, start,
                            BatchSettings(stm=key[1], k_sigma=None)) for key in fits}  # fmt: skip
    for optimizer in ("lm", "gn"):
        state, iterations, wall = orekit_fit(spec, obs, start, optimizer)
        name = "Levenberg-Marquardt" if optimizer == "lm" else "Gauss-Newton"
        print(f"Orekit {name} (DP853, Cartesian): {iterations} iterations, {wall:.3f} s "
              f"(after JIT warm-up); |dr| truth {np.linalg.norm(state[:3] - truth[:3]):.2f} m")
        for key, res in fits.items():
            same = plain[key]
            dr = np.linalg.norm(same.cartesian[:3] - state[:3])
            dv = np.linalg.norm(same.cartesian[3:] - state[3:])
            edit = np.linalg.norm(res.cartesian[:3] - state[:3])
            print(f"   ours {key[0]:9s} {key[1]:8s} - Orekit: no editing |dr| {dr:.3e} m, "
                  f"|dv| {dv:.3e} m/s (3-sigma editing, {res.observations_rejected} rejected: "
                  f"|dr| {edit:.2f} m); our wall {same.fit_seconds:.3f} s = "
                  f"{same.fit_seconds / wall:.2f} x Orekit")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--forces", default="gravity4x4,sun,moon,srp")
    parser.add_argument("--no-orekit", action="store_true")
    args = parser.parse_args(argv)
    truth, obs, start = scenario(args.forces)
    fits = ours(args.forces, truth, obs, start)
    if not args.no_orekit:
        orekit_section(args.forces, truth, obs, start, fits)
    return 0


if __name__ == "__main__":
    sys.exit(main())
