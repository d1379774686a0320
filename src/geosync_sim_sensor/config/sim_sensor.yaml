# Parameters of sim_sensor_node (geosync_sim_sensor), e.g.
#   sim_sensor_node --ros-args --params-file sim_sensor.yaml -p rate:=60.0
# Keyed "/**" so the file still applies when the node is renamed or namespaced. The nested
# site/object/schedule/noise/model keys are the scenario (one site, one object); they mean
# exactly what they mean in a scenario file (config/default_scenario.yaml) and have its
# defaults. Set scenario_file instead for several sites/objects or for gaps.
/**:
  ros__parameters:
    # str, geosync scenario YAML; when set it replaces every site/object/schedule/noise/
    # model parameter below. Default "" (use the parameters).
    scenario_file: ""
    # dimensionless, publishing speed: 1 = real time (from the first observation), > 1
    # accelerated, 0 = as fast as possible. Range [0, 1e6]. Default 1.0.
    rate: 1.0
    # bool, publish /clock with the scenario time (for use_sim_time nodes). Default false.
    publish_clock: false
    # Hz (wall clock), /clock messages per second between observations. Range [0.1, 1000].
    # Default 40.0.
    clock_frequency: 40.0
    # s (wall clock), pause after start-up before the first observation. Range [0, 3600].
    # Default 0.5.
    start_delay: 0.5
    # int, wait until the observations topic has this many subscribers (0 = don't wait).
    # Range [0, 1000]. Default 0.
    wait_for_subscribers: 0
    # s (wall clock), stop waiting for subscribers after this. Range [0, 3600]. Default 10.0.
    wait_timeout: 10.0
    # bool, publish the observations again and again. Default false.
    loop: false
    # bool, shut down once every observation is published and the linger is over; false
    # keeps the node (and its latched sites) up until stopped. Default false.
    exit_when_done: false
    # s (wall clock), stay up after the last observation before exiting. Range [0, 3600].
    # Default 1.0.
    linger: 1.0
    # int, events published between waits until every matched reader acknowledged every
    # message so far (flow control: the player never outruns its slowest reader, and each
    # writer keeps at least this many messages, so none is overwritten unacknowledged).
    # Range [1, 1000000]. Default 1000.
    ack_batch: 1000
    # s (wall clock), longest wait for one batch (and for the last one) to be acknowledged;
    # then playback stops, the failure is logged and reported, and the node exits with
    # code 1. Range [0.1, 86400]. Default 60.0.
    ack_timeout: 60.0
    # s (wall clock), period of the playback status on /diagnostics ("<node>: playback":
    # published, published.<topic>, total.<topic>, done, acknowledged). Range [0.01, 3600].
    # Default 1.0.
    diagnostics_period: 1.0
    site:
      id: AMOS                      # str, site identifier. Default AMOS.
      latitude_deg: 20.7083         # deg, geodetic latitude (WGS84). Default 20.7083.
      longitude_deg: -156.2567      # deg, east positive, (-180, 180]. Default -156.2567.
      height_m: 3058.0              # m, above the WGS84 ellipsoid. Default 3058.0.
      elevation_mask_deg: 10.0      # deg, lowest observed elevation. Default 10.0.
      sun_altitude_limit_deg: -12.0 # deg, dark when the Sun is below this. Default -12.0.
    object:
      id: TDRS-8                    # str, object identifier. Default TDRS-8.
      epoch: "2005-07-02T00:00:00Z" # UTC ISO 8601, epoch of the elements. Default as shown.
      a_m: 42163920.3               # m, semimajor axis (GCRF osculating). Default 42163920.3.
      e: 0.00027562                 # -, eccentricity. Default 0.00027562.
      i_deg: 2.6491                 # deg, inclination. Default 2.6491.
      raan_deg: 263.923             # deg, right ascension of the node. Default 263.923.
      argp_deg: 189.3889            # deg, argument of perigee. Default 189.3889.
      mean_anomaly_deg: 12.5343     # deg, mean anomaly. Default 12.5343.
      area_m2: 65.65                # m^2, SRP cross-section. Default 65.65.
      mass_kg: 1733.4973            # kg, mass. Default 1733.4973.
      cr: 1.38251                   # -, SRP reflectivity coefficient. Default 1.38251.
      forces: "twobody,gravity4x4,sun,moon,srp"  # truth force model. Default as shown.
    schedule:
      start: ""                     # UTC ISO 8601; "" = the object epoch. Default "".
      nights: 2                     # int, days (24 h) simulated, 1..366. Default 2.
      cadence_s: 120.0              # s, interval between observations. Default 120.0.
      night_length_h: 0.0           # h, observe at most this long after dusk; 0 = whole
                                    # night. Default 0.0.
      track_s: 0.0                  # s, track length; 0 = continuous. Default 0.0.
      track_gap_s: 0.0              # s, pause between tracks. Default 0.0.
      min_illumination: 1.0         # -, sunlit fraction required. Default 1.0.
      truth_step_s: 60.0            # s, truth spacing (unused by the node). Default 60.0.
    noise:
      enabled: true                 # bool, false = perfect observations. Default true.
      sigma_azimuth_arcsec: 2.0     # arcsec, 1-sigma of azimuth (> 0). Default 2.0.
      sigma_elevation_arcsec: 2.0   # arcsec, 1-sigma of elevation (> 0). Default 2.0.
      bias_azimuth_arcsec: 0.0      # arcsec, constant azimuth bias. Default 0.0.
      bias_elevation_arcsec: 0.0    # arcsec, constant elevation bias. Default 0.0.
      seed: 1                       # int >= 0, noise seed. Default 1.
    model:
      light_time: true              # bool, light-time correction. Default true.
      aberration: false             # bool, annual + diurnal aberration. Default false.
      eop_policy: raise             # "raise" or "zero" outside the EOP table. Default raise.
    detections:
      labelled: true                # bool, false = publish Tracklets without object id on
                                    # `tracklets` instead of observations. Default true.
      false_per_hour: 0.0           # clutter (star) tracklets per site and observing hour,
                                    # >= 0. Default 0.0.
      clutter_points: 0             # int, observations per clutter tracklet; 0 = the track
                                    # length (4 when observing continuously). Default 0.
