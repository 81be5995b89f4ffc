"""The paper's reference figures, in one place and in SI units (Fortineau, Padois, Daney,
"Prediction of pose errors implied by external forces applied on robots", hal-04410256).

This module imports nothing: every layer may read it, and the numbers are only numbers. The
tables, reports and console lines that put a campaign's figures beside the paper's take them
from here.
"""

# Section IV-B, simulated campaign: the Cartesian computed torque, ±20 N steps along x, y, z.
PAPER_CONTROLLER = "cartesian_ct"
# Static median error and IQR per axis [µm].
PAPER_STATIC = {"x": (0.16, 4.61), "y": (0.20, 5.67), "z": (0.10, 3.59)}
# Configurations kept of those sampled.
PAPER_KEPT = (767, 1000)

# Section VI-A, Table I on the real Panda: the forces of its columns [N], in order.
PAPER_FORCES_N = (40.0, 25.0, 10.0, -10.0, -25.0)
# Table I [mm], as printed: per configuration and axis, for each force of PAPER_FORCES_N in
# turn, ‖ε‖ mean, ‖ε‖ std, ‖ε̂‖ and err.
PAPER_TABLE1_MM = """
1 x 24.94 0.11 27.6  2.7 15.18 0.13 17.4  2.2 6.06 0.10 7.1  1.0 5.25 0.09 7.1 1.8 15.40 0.16 17.8 2.4
1 y 24.09 0.06 25.5  1.4 14.27 0.07 15.9  1.6 4.86 0.09 6.3  1.5 3.50 0.04 6.3 2.8 11.03 0.11 15.6 4.6
1 z  7.22 0.08  8.3  1.0  4.60 0.07  5.3  0.7 1.56 0.03 2.1  0.6 0.65 0.05 2.2 1.6  3.25 0.06  5.6 2.4
2 x 24.90 0.07 27.7  2.8 14.43 0.07 17.2  2.8 5.47 0.08 6.8  1.4 4.93 0.07 6.8 1.8 13.90 0.13 16.8 2.8
2 y 22.44 0.10 21.7 -0.8 14.25 0.07 13.7 -0.6 5.78 0.08 5.5 -0.3 4.46 0.10 5.6 1.1 12.56 0.11 14.2 1.6
2 z 18.35 0.13 22.6  4.3 10.34 0.11 14.4  4.0 3.72 0.04 5.8  2.1 5.32 0.14 6.0 0.7 14.00 0.15 15.1 1.1
3 x 18.30 0.04 20.8  2.5 11.02 0.02 13.3  2.3 4.38 0.05 5.4  1.0 2.16 0.06 5.5 3.4  8.31 0.08 14.0 5.7
3 y 15.80 0.08 19.6  3.8  9.09 0.05 12.1  3.0 2.87 0.05 4.8  1.9 2.71 0.04 4.7 2.0  8.08 0.05 11.5 3.5
3 z 17.68 0.08 24.6  7.0  9.56 0.07 15.2  5.7 3.35 0.03 6.0  2.7 4.50 0.09 6.0 1.5 13.29 0.04 14.7 1.4
4 x 20.12 0.07 21.0  0.9 12.72 0.05 13.3  0.6 5.10 0.13 5.4  0.3 1.16 0.04 5.5 4.3  7.36 0.13 13.7 6.4
4 y 16.38 0.14 17.5  1.2 10.30 0.19 11.0  0.7 3.79 0.11 4.5  0.7 1.71 0.09 4.5 2.8  6.98 0.19 11.3 4.3
4 z 22.51 0.12 27.9  5.4 12.68 0.03 17.5  4.8 4.51 0.04 7.0  2.5 4.25 0.08 7.0 2.7 14.20 0.06 17.4 3.2
"""
# Its overall figures (section VI-A) [m and fraction].
PAPER_OVERALL = {
    "per_axis_error_mean": 0.14e-3,
    "per_axis_error_std": 2.12e-3,
    "norm_error_mean": 2.35e-3,
    "norm_error_std": 1.67e-3,
    "expected_norm_mean": 12.21e-3,
    "expected_norm_std": 6.97e-3,
    "overestimated": 0.95,
}

# Section VI-B, two Pandas carrying one load [m], mean ± std: eq. 22's error over 3
# configurations x 6 repetitions x the gain pairs, and the compensated deviation's difference
# to the original.
PAPER_EQ22_ERROR = (0.12e-3, 0.22e-3)
PAPER_COMPENSATION = (0.34e-3, 0.03e-3)
