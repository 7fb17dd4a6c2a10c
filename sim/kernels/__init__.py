"""Pure numeric kernels in nondimensional CR3BP units (LU, TU, rad): no I/O, no configuration.

constants (mu, LU, TU, conversions), dynamics (CR3BP equations, Jacobian, Jacobi constant), propagate
(trajectories with STMs), measurement (direction cosines and rates, H, R, information gain),
information (projected information, Cauchy-Green tensor, Theorem 1), visibility (Sun/Earth/Moon
geometry, brightness, slewing), process_noise (white-acceleration Q). Nothing here imports the rest of
the project.
"""
