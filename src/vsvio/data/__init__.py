"""Datasets: KITTI odometry (real or simulated), EuRoC, training windows and the simulator."""
