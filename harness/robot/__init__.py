"""The robot: its description, its two models (MuJoCo and Pinocchio) built from one URDF, its
batched kinematics and the self-collision check."""
