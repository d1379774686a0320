# geosync observation scenario: the defaults, every key with its unit and default value.
#
# `geosync simulate --scenario FILE.yaml --out DIR` reads a file like this one; every key is
# optional (a missing key takes the default shown here) and unknown keys are refused. The
# defaults reproduce the paper's TDRS 8 case (Table 1) seen from AMOS, Maui, for two nights.
# Angles in degrees and arcseconds here (they are converted to rad internally); times are
# UTC ISO 8601 ("2005-07-02T00:00:00Z").

# Observing sites (a list; each observes every object). Default: AMOS only.
sites:
  - id: AMOS                      # str, site identifier (SensorSite.site_id). Default AMOS.
    latitude_deg: 20.7083         # deg, geodetic (WGS84), north positive. Default 20.7083.
    longitude_deg: -156.2567      # deg, east positive, in (-180, 180]. Default -156.2567.
    height_m: 3058.0              # m, above the WGS84 ellipsoid. Default 3058.0.
    elevation_mask_deg: 10.0      # deg, observe only above this elevation. Default 10.0.
    sun_altitude_limit_deg: -12.0 # deg, observe only while the Sun is below this. Default -12.

# Observed objects (a list). Osculating Keplerian elements in GCRF at `epoch`.
# Default: TDRS 8, the paper's Table 1.
objects:
  - id: TDRS-8                    # str, object identifier. Default TDRS-8.
    epoch: "2005-07-02T00:00:00Z" # UTC ISO 8601, epoch of the elements. Default as shown.
    a_m: 42163920.3               # m, semimajor axis. Default 42163920.3 (42,163.9203 km).
    e: 0.00027562                 # -, eccentricity, in [0, 0.9). Default 0.00027562.
    i_deg: 2.6491                 # deg, inclination, in [0, 90). Default 2.6491.
    raan_deg: 263.923             # deg, right ascension of the ascending node. Default 263.923.
    argp_deg: 189.3889            # deg, argument of perigee. Default 189.3889.
    mean_anomaly_deg: 12.5343     # deg, mean anomaly. Default 12.5343.
    area_m2: 65.65                # m^2, cross-section for solar radiation pressure. Default 65.65.
    mass_kg: 1733.4973            # kg, spacecraft mass. Default 1733.4973.
    cr: 1.38251                   # -, SRP reflectivity coefficient C_r. Default 1.38251.
    # Force model of the truth (ForceModel.from_spec tokens: twobody, gravityNxM, sun,
    # moon, srp). Default "twobody,gravity4x4,sun,moon,srp" (integrated with DOP853).
    forces: "twobody,gravity4x4,sun,moon,srp"
    # Impulsive burns (a list, time order, after `epoch` and inside the scenario span):
    # {utc: UTC ISO 8601, dv_ric_mps: [r, i, c]}, the velocity change in m/s along the
    # radial, in-track and cross-track axes of the pre-burn state. Default [] (none).
    maneuvers: []
    # Stationkeeping policy, or null (uncontrolled): {longitude_deg: box centre, deg east
    # (required); box_deg: half width of the mean-longitude box, default 0.05;
    # inclination_max_deg: N-S burn above this, null = no N-S control, default 0.05;
    # check_hour_utc: daily check time, h UTC, default 12.0}. A daily planner adds
    # east-west (in-track) and north-south (cross-track, at a node) burns. Default null.
    stationkeeping: null

# When observations are taken: every `cadence_s` from `start` for `nights` x 24 h, at the
# instants where the site is dark, the object above the mask and sunlit, outside `gaps`,
# and within `night_length_h` of dusk and inside a track.
schedule:
  start: null                     # UTC ISO 8601; null = the first object's epoch. Default null.
  nights: 2                       # int, scenario length in days (24 h each), 1..366. Default 2.
  cadence_s: 120.0                # s, interval between observations (>= 1). Default 120.0.
  night_length_h: null            # h, observe at most this long after dusk; null = whole
                                  # night. Default null.
  track_s: 0.0                    # s, observe in tracks of this length; 0 = continuously.
                                  # Default 0.0.
  track_gap_s: 0.0                # s, pause between tracks (needs track_s > 0). Default 0.0.
  gaps: []                        # list of {start: UTC, end: UTC[, site: id]}: no
                                  # observations in [start, end) at that site (no site =
                                  # every site), e.g. clouds. Default [] (none).
  min_illumination: 1.0           # -, sunlit fraction required (conical Earth shadow),
                                  # 1 = fully sunlit, 0 = also in umbra. Default 1.0.
  truth_step_s: 60.0              # s, spacing of the states in truth.csv. Default 60.0.

# Measurement errors added to the modelled angles: truth + bias + sigma * N(0, 1).
noise:
  enabled: true                   # bool, false = perfect observations. Default true.
  sigma_azimuth_arcsec: 2.0       # arcsec, 1-sigma of the azimuth angle (> 0; also the
                                  # reported sigma_azimuth). Default 2.0.
  sigma_elevation_arcsec: 2.0     # arcsec, 1-sigma of the elevation (> 0). Default 2.0.
  bias_azimuth_arcsec: 0.0        # arcsec, constant azimuth bias. Default 0.0.
  bias_elevation_arcsec: 0.0      # arcsec, constant elevation bias. Default 0.0.
  seed: 1                         # int >= 0, random seed: same seed, same noise. Default 1.

# Measurement model (the estimator's own, geosync_propagator.core.observation).
model:
  light_time: true                # bool, correct for the light time. Default true.
  aberration: false               # bool, annual + diurnal aberration. Default false.
  eop_policy: raise               # "raise" outside the IERS EOP table, or "zero" (dUT1 = xp =
                                  # yp = 0). Default raise.

# How detections are issued.
detections:
  labelled: true                  # bool, false = every observation and tracklet without an
                                  # object id; `geosync simulate` writes a truth file naming
                                  # the object (or `clutter`) behind each. Default true.
  false_per_hour: 0.0             # clutter (false) tracklets per site and observing hour:
                                  # stars, fixed in RA/Dec, with the real tracklets' sigmas
                                  # and cadence. >= 0. Default 0.0.
  clutter_points: 0               # int, observations per clutter tracklet; 0 = the track
                                  # length (track_s / cadence_s; 4 if observing
                                  # continuously). Default 0.
