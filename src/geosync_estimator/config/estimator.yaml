# estimator_node parameters (SI units). Read at start-up; runtime changes are refused.
# Keyed /**: so the file still matches when the node name or namespace is remapped.
/**:
  ros__parameters:
    night_gap: 10800.0          # s, a silence longer than this separates two nights; > 0 (default 10800.0 = 3 h)
    nights_per_window: 2        # closed nights per fit window, sliding by one night; >= 1 (default 2)
    max_future: 86400.0         # s, reject stamps more than this after the newest accepted one (default 86400.0)
    method: "hybrid"            # state space fitted: "hybrid" | "cartesian" | "both" (one estimate per space) (default "hybrid")
    forces: "twobody,gravity4x4,sun,moon,srp"  # force-model tokens (default as shown)
    mass: 1733.4973             # kg, spacecraft mass for SRP (default 1733.4973, TDRS 8)
    area: 65.65                 # m^2, SRP area (default 65.65)
    cr: 1.38251                 # reflectivity coefficient C_r, [0, 2] (default 1.38251)
    step: 60.0                  # s, fixed RK5 step of the fit, [1, 3600] (default 60.0)
    max_iterations: 25          # batch iteration limit (default 25)
    shard_index: 0              # this node's shard: keeps objects with crc32(object_id) % shard_count == shard_index (default 0)
    shard_count: 1              # number of estimator shards, >= 1 (default 1)
    diagnostics_period: 1.0     # s, /diagnostics publication period (default 1.0)
    site_grace: 5.0             # s (wall), hold an observation of a not yet known site this long for its SensorSite, then reject it as unknown_site; 0 = reject at once, [0, 3600] (default 5.0)
