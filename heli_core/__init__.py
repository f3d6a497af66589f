"""heli-sil core: model, integrator, LQR design, PID, NNPD, reference and metrics.

Plain numpy/scipy; imports no rclpy. Time steps and random generators are arguments.
"""
