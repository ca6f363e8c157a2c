"""Identifiability, observability, metrics, statistics, plausibility, the calibrated region."""
