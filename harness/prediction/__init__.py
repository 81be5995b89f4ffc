"""Predictions of the static deviation, computed with Pinocchio, never with the simulator."""
