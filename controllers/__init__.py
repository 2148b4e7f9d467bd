"""Braking and steering controllers (CasADi MPC to come) and baselines."""
