"""ROS-free numerical core (numpy only).

Modules
-------
hysteresis   extended hysteresis characteristic, eqs. (3)-(6), scalar actuator
batch        the same map for N independent actuators at once
uncertainty  Assumption 2.1: nominal values, bounds, worst-case corners
"""
