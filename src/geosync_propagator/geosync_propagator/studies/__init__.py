"""Reproductions of the paper's numerical studies (not part of the numeric core).

Modules here may use matplotlib (Agg backend) and write files; the core never imports them.
"""
