"""Reproductions of the paper's estimation studies (``geosync study``)."""
