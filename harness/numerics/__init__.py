"""Small compiled numerics shared by the controllers, the robot models and the simulation: dense
linear algebra and a QP solver for a few variables, inlined into Numba kernels."""
