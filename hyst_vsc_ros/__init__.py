"""hyst_vsc_ros: robust sliding-mode control of plants with uncertain hysteresis actuators.

Implements Corradini, Orlando & Parlangeli, "Robust stabilization of nonlinear plants
with uncertain hysteresis-like actuator nonlinearities", as a ROS 2 Jazzy package.

Layout
------
core/   the mathematics, numpy only (no ROS imports)
io/     MCAP logs and YAML configuration files
nodes/  the three rclpy nodes (plant, actuator, controller), thin around ``core``
cli.py  the project command ``hyst-vsc``
"""

__version__ = "0.1.0"
