"""geosync_propagator package."""
