"""Pose planning: D-/A-optimal designs and pose sampling."""
