"""Kinematic and measurement models: the arm, its parameters, frames, the shipped robots."""
