# association_node parameters (SI units). Read at start-up; runtime changes are refused.
# Keyed /**: so the file still matches when the node name or namespace is remapped.
/**:
  ros__parameters:
    gate_probability: 0.999     # chi-square gate quantile on d2 (4 dof: two angles, two rates); 0.999 -> d2 <= 18.47, [1e-6, 1 - 1e-12] (default 0.999)
    ambiguity_margin: 9.2103    # d2 units: an assignment whose best alternative (the tracklet to another object) costs less than this more is AMBIGUOUS; 2 ln 100 = the chosen hypothesis < 100x as likely, [0, 1e6] (default 9.2103)
    prediction_step: 600.0      # s, catalogue prediction grid step; cubic Hermite interpolation between nodes, error <= 1.9e-8 rad at 600 s (grows as step^4), [1, 3600] (default 600.0)
    propagation_step: 2880.0    # s, RK8 step of the one shared catalogue propagation (with STMs): 8.5e-3 m after 2 days at 2880 s (truncation ~ step^8), [1, 3600] (default 2880.0)
    forces: "twobody,gravity4x4,sun,moon,srp"  # catalogue prediction force model (default as shown)
    scan_latency: 600.0         # s of data time: a tracklet is associated once its site's newest observation is this far past its last one (its scan has closed), [0, 86400] (default 600.0)
    ack_timeout: 60.0           # s of wall time the batch thread waits for the readers of associations and tracklets to acknowledge (it publishes 50 at a time), then counts ack_timeouts, [0.1, 86400] (default 60.0)
    site_grace: 5.0             # s of wall time a tracklet of a not yet known site is held for its SensorSite (counted pending), then rejected unknown_site, [0, 3600] (default 5.0)
    batch_span: 10800.0         # s of data time, longest span of one batch (the ready tracklets ending within it of the earliest; the rest wait for the next): decisions then do not depend on the replay speed; 0 = unbounded, [0, 1e9] (default 10800 = 3 h)
    idle_flush: 5.0             # s of wall time without a new tracklet after which every waiting tracklet is associated (end of night / replay), [0.01, 3600] (default 5.0)
    catalogue_wait: 30.0        # s of wall time after the first tracklet the node waits for a catalogue (any converged estimate); then, with still none, it decides the tracklets NEW and initiates objects from them (a survey from nothing), [0, 1e9] (default 30.0)
    diagnostics_period: 1.0     # s, /diagnostics publication period, [0.01, 3600] (default 1.0)
    eop_file: ""                # IERS finals2000A file replacing the EOP table process-wide; "" = the table shipped by astropy-iers-data (default "")
    # Track initiation from NEW tracklets (core.track_initiation):
    initiation_horizon: 172800.0       # s of data time after which a NEW tracklet not linked into a new object is CLUTTER, [3600, 2592000] (default 172800 = 2 days)
    chain_gap: 3600.0                  # s, largest gap between chained tracklets of one site, [60, 86400] (default 3600)
    max_drift: 3.0                     # deg/day, largest longitude drift the pair pre-gate allows, [0, 360] (default 3.0)
    min_tracklets: 3                   # tracklets of a promoted object (>= 2 sites or nights), [3, 1000] (default 3)
    initiation_gate_probability: 0.999 # chi-square quantile (2N - 6 dof) of the confirming fit's residuals, [1e-6, 1 - 1e-12] (default 0.999)
    max_position_sigma: 10000.0        # m, largest position 1-sigma of a promoted fit, [1, 1e8] (default 10000)
    pool_capacity: 10000               # NEW tracklets kept for linking; beyond, the oldest are CLUTTER (counted initiation_dropped), [1, 1e7] (default 10000)
    # Re-acquisition after a burn (core.reacquisition):
    maneuver_sigma_v: [0.3, 0.3, 3.0]  # m/s, burn 1-sigma per RIC axis (or one value) widening the left-over objects' covariance for the NEW tracklets' second pass; [0.0] disables (default [0.3, 0.3, 3.0])
