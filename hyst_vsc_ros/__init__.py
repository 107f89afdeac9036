"""hyst_vsc_ros: robust sliding-mode control of plants with uncertain hysteresis actuators.

Implements Corradini, Orlando & Parlangeli, "Robust stabilization of nonlinear plants
with uncertain hysteresis-like actuator nonlinearities", as a ROS 2 Jazzy package.

Layout (a layer imports only those above it; test/test_layers.py checks it)
---------------------------------------------------------------------------
core/           the mathematics, numpy and numba only (no ROS imports)
io/bag/         ROS 2 bags (rosbag2 layout, MCAP, CDR), knowing nothing of this package
distributed     local pool or Dask mapper for study chunks; progress: progress lines
params_spec     the table of every parameter (names, defaults, ranges, meaning)
topics          topic names, types and QoS
experiment      parameter values -> core objects (validation and builders)
io/             this package's run logs and parameter files, on top of io/bag/
offline         a parameter file run in one process (``Run``); argtypes: argparse types
studies/        Monte Carlo, certificate, design map over many runs; resim of one log
nodes/          the rclpy nodes, thin around ``core``
plotting/       matplotlib figures of core and study results
commands/       the subcommands of ``hyst-vsc``; cli: the command itself
"""

__version__ = "0.1.0"
