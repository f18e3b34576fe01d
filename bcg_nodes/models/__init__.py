"""Trained models shipped with the package (package data, found next to this file).

``bp_ridge.json``: the data-driven BP estimator, one ridge bundle per sensor
(`bcg_nodes.core.bp_estimator.load_bundles`, ``SHIPPED_MODEL``), trained by
``bcg estimate train`` on a simulated cohort made by ``bcg estimate simulate``; its
``training`` metadata names the cohort (docs/bp_estimation.md, 'The shipped model').
"""
