"""geosync_sim_sensor package."""
