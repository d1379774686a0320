# Four GEO objects near 145-160 deg W seen from AMOS for two nights, two-body truth (fast):
# the suite's multi-object scenario (test/test_pipeline_shards.py). Keys and units as in
# src/geosync_sim_sensor/config/default_scenario.yaml. With two estimator shards the ids
# split 2 + 2 (crc32(id) % 2: GEO-145W, GEO-150W -> 0; GEO-155W, GEO-160W -> 1).
# Mean anomalies are TDRS 8's (~171 deg W at the epoch) plus the longitude offset.
objects:
  - {id: GEO-145W, a_m: 42164170.0, e: 0.0002, i_deg: 0.05, raan_deg: 263.923,
     argp_deg: 189.3889, mean_anomaly_deg: 38.5, forces: twobody}
  - {id: GEO-150W, a_m: 42164000.0, e: 0.0004, i_deg: 1.2, raan_deg: 263.923,
     argp_deg: 189.3889, mean_anomaly_deg: 33.5, forces: twobody}
  - {id: GEO-155W, a_m: 42164300.0, e: 0.0001, i_deg: 3.5, raan_deg: 80.0,
     argp_deg: 10.0, mean_anomaly_deg: 31.8, forces: twobody}
  - {id: GEO-160W, a_m: 42163920.3, e: 0.00027562, i_deg: 2.6491, raan_deg: 263.923,
     argp_deg: 189.3889, mean_anomaly_deg: 23.5, forces: twobody}
schedule:
  cadence_s: 900.0
