"""The simulated plant: force-step episodes stepped in lockstep in ``mujoco.batch``."""
