"""Simulated sessions with their ground truth: presets, sensor, the simulated robot."""
