"""MuJoCo validation harness for the static pose deviations that external forces cause on a
torque-controlled Franka Panda (Fortineau, Padois, Daney, hal-04410256)."""

__version__ = "0.1.0"
