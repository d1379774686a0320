"""Maneuver detection and burn estimation over many simulated GEO objects (issue 12 goals).

Each object (TDRS 8's orbit shifted by up to +-10 deg in longitude, in view of AMOS;
two-body, 2 arcsec, 300 s cadence) is observed four nights; objects alternate an in-track,
a cross-track and no burn of ``--dv`` m/s between nights 2 and 3 (``--burn-free``: no burn
at all). Per object: the prior is the fit of nights 1-2 and night 3 is tested
(``assess_night``); with a burn, it is estimated (``estimate_burn``, direction free,
without a radial component, and the hypothesis chosen by the data) from the prior and a
fit of nights 3-4; without, night 4 is tested too against the fit of nights 2-3 (a second
burn-free object-night), and nights 3 and 4 are tested as after a restart
(``post_burn.post_burn_test``: night 3 by one orbit through nights 2 and 3, night 4 through
3 and 4; two more burn-free object-nights, counted apart). Prints the detection rate at the
first night after the burn, the latency, false alarms per 1,000 object-nights with the
burn-free statistics' means (their calibration), the dv error against the goal
max(10 % |dv|, 5 mm/s), whether the epoch window holds the truth, wall and CPU time.

    .venv/bin/python bench/bench_maneuvers.py --objects 30 --dv 0.05
    .venv/bin/python bench/bench_maneuvers.py --objects 100 --burn-free
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.stats import chi2

from geosync_estimator.core.batch import BatchSettings, fit_batch
from geosync_estimator.core.iod import circular_geo_iod
from geosync_estimator.core.maneuver_detection import DetectionConfig, assess_night
from geosync_estimator.core.maneuver_estimation import estimate_burn
from geosync_estimator.core.measurements import Observations
from geosync_estimator.core.post_burn import post_burn_tests
from geosync_estimator.core.tracking_records import TrackedObservation
from geosync_estimator.core.window_fit import PriorEstimate, WindowFitConfig
from geosync_propagator.core.forces import ForceModel
from geosync_propagator.core.observation import Site
from geosync_propagator.core.timescales import Epoch
from geosync_sim_sensor.core.scenario import scenario_from_dict
from geosync_sim_sensor.core.simulator import simulate

START = Epoch.from_utc_iso("2005-07-02T00:00:00Z")
BURN_UTC = "2005-07-04T00:00:00Z"
WINDOW = WindowFitConfig(forces="twobody", settings=BatchSettings(step=60.0))
KINDS = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), None)  # in-track, cross-track, no burn


def _night_obs(sim, days) -> Observations:
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in sim.scenario.sites}  # fmt: skip
    sel = [(Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec), o) for o in sim.observations]
    sel = [(e, o) for e, o in sel if int((e - START) // 86_400.0) in days]
    return Observations.build([e for e, _ in sel], [o.azimuth for _, o in sel],
                              [o.elevation for _, o in sel], [o.sigma_azimuth for _, o in sel],
                              [o.sigma_elevation for _, o in sel],
                              [sites[o.site_id] for _, o in sel])  # fmt: skip


def _estimate(obs: Observations) -> PriorEstimate:
    epoch = obs.epochs[-1]
    force = ForceModel.from_spec(epoch, "twobody")
    fit = fit_batch(obs, "hybrid", force, epoch, circular_geo_iod(obs, epoch, force.mu).cartesian,
                    WINDOW.settings)  # fmt: skip
    return PriorEstimate(fit.epoch, fit.cartesian, fit.covariance_cartesian)


def _tracked(sim, day: int) -> tuple[list[TrackedObservation], list[Site]]:
    """The observations of UTC day ``day`` (day 0 = 2005-07-02) and their sites."""
    sites = {s.id: Site.from_degrees(s.latitude_deg, s.longitude_deg, s.height_m, s.id)
             for s in sim.scenario.sites}  # fmt: skip
    out = []
    for o in sim.observations:
        e = Epoch.from_utc_posix(o.stamp_sec, o.stamp_nanosec)
        if int((e - START) // 86_400.0) == day:
            out.append((TrackedObservation(o.object_id, o.site_id, e, o.azimuth, o.elevation,
                                           o.sigma_azimuth, o.sigma_elevation),
                        sites[o.site_id]))  # fmt: skip
    return [t for t, _ in out], [s for _, s in out]


def _post_burn(sim, prior: PriorEstimate, p: float) -> list[float]:
    """LR statistics of nights 3 and 4 tested as after a restart at nights 2 and 3."""
    nights = [_tracked(sim, d) for d in (1, 2, 3)]
    items = [(*nights[k], *nights[k + 1], prior, None) for k in (0, 1)]
    answers = post_burn_tests(items, p, WINDOW)
    return [a.statistic if not isinstance(a, Exception) else float("nan") for a in answers]


def _burn_row(est, kind, dv: float) -> tuple[float, float, bool]:
    """Largest |error| of all three and of the in-track/cross-track dv (m/s), window ok."""
    truth_t = Epoch.from_utc_iso(BURN_UTC)
    error = np.abs(est.dv_ric - dv * np.array(kind))
    ok = est.window[0] - truth_t <= 0.0 <= est.window[1] - truth_t
    return float(error.max()), float(error[1:].max()), bool(ok)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=9)
    parser.add_argument("--dv", type=float, default=0.05, help="m/s, burn size")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--burn-free", action="store_true", help="no object burns")
    args = parser.parse_args()
    wall, cpu = time.perf_counter(), time.process_time()
    config = DetectionConfig(window=WINDOW)
    goal = max(0.1 * args.dv, 5e-3)
    detected, latency, calibration, alarms, lr = [], [], [], [], []
    rows: dict[bool | None, list[tuple[float, float, bool]]] = {True: [], False: [], None: []}
    for k in range(args.objects):
        kind = None if args.burn_free else KINDS[k % len(KINDS)]
        shift = (0.7 * k) % 20.0 - 10.0  # deg of mean anomaly = deg of longitude
        obj = {"id": f"OBJ-{k}", "forces": "twobody", "mean_anomaly_deg": 12.5343 + shift}
        if kind is not None:
            obj["maneuvers"] = [{"utc": BURN_UTC, "dv_ric_mps": [args.dv * c for c in kind]}]
        sim = simulate(scenario_from_dict({
            "objects": [obj], "noise": {"seed": args.seed + k},
            "schedule": {"nights": 4, "cadence_s": 300.0, "truth_step_s": 300.0}}))  # fmt: skip
        before, third = _night_obs(sim, (0, 1)), _night_obs(sim, (2,))
        prior = _estimate(before)
        a = assess_night(prior, third, config)
        if kind is None:
            b = assess_night(_estimate(_night_obs(sim, (1, 2))), _night_obs(sim, (3,)), config)
            alarms += [a.detected, b.detected]
            calibration += [(x.residual_chi2 / x.residual_dof, *x.element_chi2) for x in (a, b)]
            lr += _post_burn(sim, prior, config.false_alarm_probability)
            continue
        detected.append(a.detected)
        latency.append(a.epoch - Epoch.from_utc_iso(BURN_UTC))
        post = _estimate(_night_obs(sim, (2, 3)))
        for free in (True, False, None):
            est = estimate_burn(prior, post, before.epochs[-1], third.epochs[0], WINDOW,
                                radial_free=free)  # fmt: skip
            rows[free].append(_burn_row(est, kind, args.dv))
            print(f"{obj['id']}: burn axis {'RIC'[int(np.argmax(kind))]} "
                  f"detected={a.detected} group={a.element_group} "
                  f"chi2_r/gate={a.residual_chi2 / a.residual_gate:.2f} "
                  f"radial_free={free} dv={np.round(est.dv_ric, 4)} epoch error "
                  f"{est.epoch - Epoch.from_utc_iso(BURN_UTC):+.0f} s "
                  f"(sigma {est.sigma:.0f} s)")  # fmt: skip
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    if detected:
        rate = float(np.mean(detected))
        print(f"burns {len(detected)}: detected at the first night after {sum(detected)} "
              f"({rate:.1%}; goal 100 %, ratio {rate:.3f}); latency {np.mean(latency) / 3600:.1f}"
              " h after the burn (the night's last observation; mean)")  # fmt: skip
    if alarms:
        fa = 1000.0 * sum(alarms) / len(alarms)
        c = np.array(calibration)
        print(f"false alarms: {sum(alarms)} in {len(alarms)} burn-free object-nights = "
              f"{fa:.1f} per 1,000 (goal <= 1, ratio {fa:.2f}; zero in N bounds the rate "
              f"only to 3000/N = {3000 / len(alarms):.0f} per 1,000 at 95 %)")  # fmt: skip
        print("burn-free statistics, means (expected: 1 per dof, 2 per group): residual "
              f"chi2/dof {c[:, 0].mean():.3f}, element chi2 E-W/N-S/ecc "
              + "/".join(f"{m:.2f}" for m in c[:, 1:].mean(axis=0)))  # fmt: skip
    if lr:
        x = np.array(lr)
        gate = float(chi2.isf(config.false_alarm_probability, 6))
        fa = 1000.0 * float(np.sum(x > gate)) / len(x)
        print(f"post-burn test: {int(np.sum(x > gate))} alarms in {len(x)} burn-free "
              f"object-nights = {fa:.1f} per 1,000 (goal <= 1, ratio {fa:.2f}); failed fits "
              f"{int(np.isnan(x).sum())}; LR mean {np.nanmean(x):.2f} (expected 6), "
              f"P(LR > chi2(6) 99 %) {np.nanmean(x > chi2.ppf(0.99, 6)):.3f} (expected "
              "0.010)")  # fmt: skip
    for free, label in ((True, "direction free"), (False, "no radial component"),
                        (None, "chosen by the data")):
        if rows[free]:
            r = np.array(rows[free])
            print(f"dv error, {label}: worst of 3 components {r[:, 0].max() * 1e3:.2f} mm/s, "
                  f"in-track/cross-track {r[:, 1].max() * 1e3:.2f} mm/s; goal "
                  f"{goal * 1e3:.1f} mm/s, ratios {r[:, 0].max() / goal:.2f} / "
                  f"{r[:, 1].max() / goal:.2f}; epoch window holds the truth "
                  f"{int(r[:, 2].sum())}/{len(r)}")  # fmt: skip
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s ({args.objects} objects)")


if __name__ == "__main__":
    main()
