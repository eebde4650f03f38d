"""Metrics and tables over references and simulations (:mod:`~flexitraj.analysis.metrics`):
pure functions of their arguments, no plotting."""
