"""geosync_estimator package."""
