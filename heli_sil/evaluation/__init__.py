"""Offline evaluation (no rclpy): bags, their analysis, Monte Carlo, report, calibration."""
