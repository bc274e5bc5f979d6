"""
Cells to servo on.

The shipped scenarios (scenario), randomized cells (random_cell), the closed loop and its
history (loop, history), the grasp oracle (oracle), conditioning (jacobian) and the noise-free
surface Chamfer distance (surface_distance).
"""
