"""Simulation glue: params built once from config, and the one time-loop owner (``rollout``)."""
