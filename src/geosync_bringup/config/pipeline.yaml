# Parameters of the whole geosync pipeline, one section per node:
#   source (sim_sensor_node OR bag_player_node) -> [association_node] -> estimator_node
#   -> propagator_node
# Used by `geosync pipeline [--params THIS.yaml]`, `geosync demo` and
# `ros2 launch geosync_sim_sensor pipeline.launch.py params_file:=THIS.yaml`; every node is
# given the whole file and takes its own section. Sections are keyed "/**/<node name>" so
# they still match under a namespace (-r __ns:=/tracking). Units SI unless stated; the
# defaults named are the nodes' own. The per-node files (sim_sensor.yaml, bag_player.yaml,
# estimator.yaml in geosync_estimator) document the same parameters.

# ---- source A: the simulated telescope (default source) ---------------------------------
/**/sim_sensor:
  ros__parameters:
    # str, geosync scenario YAML (see default_scenario.yaml); "" = the scenario parameters
    # of sim_sensor.yaml (default: TDRS 8 from AMOS, two nights, 2 arcsec noise). Default "".
    scenario_file: ""
    # dimensionless, publishing speed: 1 = real time, > 1 accelerated, 0 = as fast as
    # possible. Range [0, 1e6]. Node default 1.0; here 0 (a pipeline run is a batch job).
    rate: 0.0
    # bool, publish /clock with the scenario time (for use_sim_time nodes). Default false.
    publish_clock: false
    # s (wall), pause after start-up before the first observation. Default 0.5.
    start_delay: 0.5
    # int, wait for this many subscribers on `observations` first (the estimator); 0 = don't
    # wait. Node default 0; here 1.
    wait_for_subscribers: 1
    # s (wall), stop waiting for subscribers after this. Default 10.0; here 30.0.
    wait_timeout: 30.0
    # bool, exit after the last observation + linger: the pipeline treats that as the end of
    # the stream and closes the open nights. Node default false; here true.
    exit_when_done: true
    # s (wall), stay up after the last observation. Default 1.0.
    linger: 1.0
    # int, messages published between waits until every reader acknowledged them all
    # (flow control: nothing is overwritten or left behind at rate 0). Default 1000.
    ack_batch: 1000
    # s (wall), longest wait for one batch's acknowledgement; then playback stops as failed
    # (exit 1) and `geosync pipeline` reports the loss (exit 3). Default 60.0.
    ack_timeout: 60.0

# ---- source B: replay of a rosbag2 bag (`geosync pipeline --bag DIR`) ------------------
/**/bag_player:
  ros__parameters:
    # str, path of the rosbag2 directory (or .mcap/.db3); --bag sets it. Required.
    bag: ""
    # bool, play the intact messages of a damaged bag. Default false.
    allow_damaged: false
    # dimensionless, replay speed as for sim_sensor. Node default 1.0; here 0.
    rate: 0.0
    # bool, publish /clock with the bag time. Default false.
    publish_clock: false
    # s (wall), pause before the first message. Default 0.5.
    start_delay: 0.5
    # int, subscribers to wait for on every replayed topic. Node default 0; here 1.
    wait_for_subscribers: 1
    # s (wall), stop waiting after this. Default 10.0; here 30.0.
    wait_timeout: 30.0
    # bool, exit after the last message + linger (end of stream). Default true.
    exit_when_done: true
    # s (wall), stay up after the last message. Default 1.0.
    linger: 1.0
    # int, messages published between waits until every reader acknowledged them all
    # (flow control: nothing is overwritten or left behind at rate 0). Default 1000.
    ack_batch: 1000
    # s (wall), longest wait for one batch's acknowledgement; then playback stops as failed
    # (exit 1) and `geosync pipeline` reports the loss (exit 3). Default 60.0.
    ack_timeout: 60.0

# ---- batch orbit determination ---------------------------------------------------------
/**/estimator:
  ros__parameters:
    night_gap: 10800.0          # s, a silence longer than this separates two nights; > 0 (default 10800.0 = 3 h)
    nights_per_window: 2        # closed nights per fit window, sliding by one night; >= 1 (default 2)
    window_mode: "silence"      # how nights are cut: "silence" (a night_gap silence of the object ends its night; estimate at the window's last observation) | "fixed" (a network around the clock: periods of window_period; every window closed at a boundary is estimated at it and fitted in one batch) (default "silence")
    window_period: 86400.0      # s, fixed mode: length of a period (a "night"), [1, 3.2e8] (default 86400.0)
    window_alignment: 0.0       # s, fixed mode: boundaries at 2000-01-01T00:00 UTC + this + k window_period, SI seconds (default 0.0: UTC midnights less 1 s per leap second since 2000, e.g. 23:59:56 UTC in 2016)
    close_latency: 1800.0       # s, fixed mode: a period closes once the node's live clock or any observation's stamp passes its end by this, or on close_nights (default 1800.0)
    workers: 0                  # processes a batch of windows is spread over (forkserver, kept alive); 0 or 1 = the node's worker thread (default 0)
    max_future: 86400.0         # s, reject stamps more than this after the node's clock (ROS time; use_sim_time + /clock in replays); past stamps are fine (default 86400.0)
    method: "hybrid"            # state space fitted: "hybrid" | "cartesian" (default "hybrid")
    forces: "twobody,gravity4x4,sun,moon,srp"  # force-model tokens (default as shown)
    mass: 1733.4973             # kg, spacecraft mass for SRP (default 1733.4973, TDRS 8)
    area: 65.65                 # m^2, SRP area (default 65.65)
    cr: 1.38251                 # reflectivity coefficient C_r, [0, 2] (default 1.38251)
    step: 60.0                  # s, fixed RK5 step of the fit, [1, 3600] (default 60.0)
    max_iterations: 25          # batch iteration limit (default 25)
    solve_cr: false             # estimate each object's SRP coefficient C_r (a priori: cr; the force model's area/mass fixed, so C_r carries the object's area-to-mass ratio; needs srp in forces): what a catalogue of unknown objects needs (default false)
    cr_sigma: 0.0               # a priori 1-sigma of a solved C_r, dimensionless, [0, 1e6]; 0 = no a priori information (default 0.0)
    shard_index: 0              # this node's shard: crc32(object_id) % shard_count == shard_index (default 0)
    shard_count: 1              # number of estimator shards, >= 1 (default 1)
    diagnostics_period: 0.5     # s, /diagnostics period (default 1.0; 0.5 here so the end of a run is seen sooner)
    site_grace: 5.0             # s (wall), hold an observation of a not yet known site this long for its SensorSite, then reject it as unknown_site; 0 = reject at once, [0, 3600] (default 5.0)
    max_observations_per_object: 50000  # most retained observations of one object; beyond: rejected as object_full (default 50000)
    max_observations: 1000000   # most retained observations in all (~312 bytes each); beyond: rejected as store_full (default 1000000)
    max_pending_fits: 2048      # most windows in flight: the largest batch fitted in lock-step; more ready windows wait (windows_waiting, fit_queue_full in /diagnostics) (default 2048)
    maneuver_detection: true    # test each new night of an object against its previous converged estimate; on a detection fit the post-burn observations only, cut the track and publish a ManeuverEvent on maneuvers (default true)
    maneuver_false_alarm_probability: 0.0001  # false-alarm probability per object-night of the maneuver tests together (Bonferroni), and of the residual chi-square test of every converged fit (fits_inconsistent), [1e-12, 0.5] (default 0.0001)
    maneuver_burn_direction: "auto"  # burn estimate's direction: "free" | "no_radial" (stationkeeping hypothesis) | "auto" (the data choose among free, no radial and one stationkeeping axis) (default "auto")
    maneuver_locate: true       # locate a detected burn inside its night (the break between tracklets that best separates pre- from post-burn observations) (default true)
    maneuver_boundary_gap: 300.0  # s, least interval between consecutive observations that is a break between tracklets, > 0 (default 300.0)
    maneuver_min_post_span: 3600.0  # s, least span of the night's observations after a break that is fitted alone (a shorter tail counts its expected chi-square; a located tail awaits the next night), >= 0 (default 3600.0)
    maneuver_min_restart_span: 14400.0  # s, least span of a post-burn test's located post-burn part that restarts the track (a shorter one awaits the next night), >= 0 (default 14400.0)
    maneuver_refine_windows: 3  # converged post-burn windows after the post-burn test's pass that re-estimate the burn, each published as the next revision only if its dv covariance is tighter; 0 = none, >= 0 (default 3)
    history_span: 5184000.0     # s, converged estimates and detected burns kept per object for its characterisation, [86400, 3.2e9] (default 5184000.0 = 60 days)
    history_max_estimates: 60   # most converged estimates kept per object (the newest), [1, 100000] (default 60)
    max_prior_age: 2592000.0    # s, an older previous estimate is not used as start or a priori; the IOD is (default 2592000.0 = 30 days)
    state_dir: ""               # directory of the durable state (SQLite, WAL), restored at start-up; "" = memory only (default "")
    eop_file: ""                # IERS finals2000A file replacing the shipped EOP table; "" = astropy-iers-data's (default "")

# ---- data association (`geosync pipeline --associate`, or an unlabelled scenario) --------
# Identifies the source's unlabelled tracklets (remapped onto `detections`) against the
# catalogue (latched orbit_estimates: a --catalogue and the estimators' own fits) and
# forwards the assigned ones, relabelled, on `tracklets` to the estimator(s). The same
# parameters as geosync_estimator's config/association.yaml.
/**/association:
  ros__parameters:
    gate_probability: 0.999     # chi-square gate quantile on d2 (4 dof: two angles, two rates); 0.999 -> d2 <= 18.47, [1e-6, 1 - 1e-12] (default 0.999)
    ambiguity_margin: 9.2103    # d2 units: an assignment whose best alternative costs less than this more is AMBIGUOUS; 2 ln 100, [0, 1e6] (default 9.2103)
    prediction_step: 600.0      # s, catalogue prediction grid step (cubic Hermite between nodes), [1, 3600] (default 600.0)
    # propagation_step (s, step of the catalogue propagation) is left at the node's default
    forces: "twobody,gravity4x4,sun,moon,srp"  # catalogue prediction force model (default as shown)
    scan_latency: 600.0         # s of data time: a tracklet is associated once its site's newest observation is this far past its last one, [0, 86400] (default 600.0)
    idle_flush: 5.0             # s of wall time without a new tracklet after which every waiting tracklet is associated (end of night / replay), [0.01, 3600] (default 5.0)
    diagnostics_period: 0.5     # s, /diagnostics period, [0.01, 3600] (default 1.0; 0.5 here so the end of a run is seen sooner)
    eop_file: ""                # IERS finals2000A file replacing the shipped EOP table; "" = astropy-iers-data's (default "")
    # Track initiation from NEW tracklets (core.track_initiation):
    initiation_horizon: 172800.0       # s of data time after which a NEW tracklet not linked into a new object is CLUTTER, [3600, 2592000] (default 172800 = 2 days)
    chain_gap: 3600.0                  # s, largest gap between chained tracklets of one site, [60, 86400] (default 3600)
    max_drift: 3.0                     # deg/day, largest longitude drift the pair pre-gate allows, [0, 360] (default 3.0)
    min_tracklets: 3                   # tracklets of a promoted object (>= 2 sites or nights), [3, 1000] (default 3)
    initiation_gate_probability: 0.999 # chi-square quantile (2N - 6 dof) of the confirming fit's residuals, [1e-6, 1 - 1e-12] (default 0.999)
    max_position_sigma: 10000.0        # m, largest position 1-sigma of a promoted fit, [1, 1e8] (default 10000)
    pool_capacity: 10000               # NEW tracklets kept for linking; beyond, the oldest are CLUTTER (counted initiation_dropped), [1, 1e7] (default 10000)

# ---- ephemeris service -----------------------------------------------------------------
/**/propagator:
  ros__parameters:
    forces: "twobody,gravity4x4,sun,moon,srp"  # force-model tokens of the predictions (default as shown)
    mass: 1733.4973             # kg, spacecraft mass for SRP (default 1733.4973)
    area: 65.65                 # m^2, SRP area (default 65.65)
    cr: 1.38251                 # reflectivity coefficient C_r, [0, 2] (default 1.38251)
    model: "hybrid"             # state space integrated: see geosync_propagator.core.dynamics.MODEL_NAMES (default "hybrid")
    step: 600.0                 # s, fixed RK5 step, [1, 3600] (default 600.0; 60 for model cartesian)
    max_points: 10000           # largest ephemeris served, points (default 10000)
    max_span: 2592000.0         # s, longest integration one request may cause (estimate epoch to the farther end) (default 2592000.0 = 30 days)
    max_concurrent_requests: 2  # predictions computed at once; more are refused as busy (default 2)
    eop_file: ""                # IERS finals2000A file replacing the shipped EOP table; "" = astropy-iers-data's (default "")
