"""Vehicle models with pluggable tyres, actuators, roads and the closed-loop simulator."""
