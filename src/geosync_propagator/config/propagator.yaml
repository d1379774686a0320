# propagator_node parameters (geosync_propagator). Units SI unless stated; every value below
# is the node's own default. Use: propagator_node --ros-args --params-file propagator.yaml
# Keyed "/**/propagator" so that the section still matches under a namespace (__ns:=/shard1).
/**/propagator:
  ros__parameters:
    # str, force-model tokens of the predictions: twobody, gravityNxM, sun, moon, srp
    # (default "twobody,gravity4x4,sun,moon,srp", the one default force model of geosync).
    forces: "twobody,gravity4x4,sun,moon,srp"
    mass: 1733.4973        # kg, spacecraft mass for SRP, [1e-6, 1e6] (default 1733.4973)
    area: 65.65            # m^2, SRP cross-section, [1e-6, 1e6] (default 65.65)
    cr: 1.38251            # reflectivity coefficient C_r, [0, 2] (default 1.38251)
    # str, state space integrated: cartesian, keplerian, synchronous,
    # synchronous-small-inclination, synchronous-linearized or hybrid (default "hybrid").
    model: "hybrid"
    # s, fixed RK5 step, [1, 3600] (default 600.0: 5e-6 m over 2 days with hybrid; use
    # 60 with model cartesian).
    step: 600.0
    max_points: 10000      # points, largest ephemeris served, [1, 1000000] (default 10000)
    # s, longest time one request may make the node integrate over: from the earlier of
    # (estimate epoch, start) to the later of (estimate epoch, stop), [60, 3.2e8]
    # (default 2592000.0 = 30 days: ~14 s of full-force work with covariance, idle core).
    max_span: 2592000.0
    # predictions computed at once, [1, 16]; a request beyond it is refused at once
    # ("busy"). The executor has this + 2 threads, so the subscriptions and refusals are
    # never blocked (default 2).
    max_concurrent_requests: 2
    # str, fixed-step method of PredictCatalogue's vectorised Cowell run: rk8 (DOP853's
    # eighth order) or rk5 (default "rk8").
    catalogue_method: "rk8"
    # s, its grid step, [1, 7200] (default 2880.0: rk8 is 8.5e-3 m from an rk5 60 s run
    # after 2 days at GEO, bench/bench_catalogue_propagation.py; the Hermite between nodes
    # 0.08 m).
    catalogue_step: 2880.0
    # objects x points of one PredictCatalogue answer, [1, 1e8] (default 1000000; 169 bytes
    # per object-point in the response: 1,040 objects x 12 h at 60 s is 749,840, 127 MB).
    max_catalogue_points: 1000000
    # str, IERS finals2000A file replacing the EOP table shipped by astropy-iers-data
    # (default "": the shipped table). Unreadable or malformed: start-up refused, exit 2.
    eop_file: ""
