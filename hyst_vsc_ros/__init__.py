"""hyst_vsc_ros: robust sliding-mode control of plants with uncertain hysteresis actuators.

Implements Corradini, Orlando & Parlangeli, "Robust stabilization of nonlinear plants
with uncertain hysteresis-like actuator nonlinearities", as a ROS 2 Jazzy package.

Layout (a layer imports only those above it)
--------------------------------------------
core/           the mathematics, numpy only (no ROS imports)
params_spec     the table of every parameter (names, defaults, ranges, meaning)
topics          topic names, types and QoS
experiment      parameter values -> core objects (validation and builders)
io/             MCAP logs and YAML configuration files
offline         a parameter file run in one process (``Run``)
studies/        Monte Carlo, robustness certificate, design map over many runs
plotting/       matplotlib figures of core and study results
nodes/          the rclpy nodes, thin around ``core``
distributed     local pool or Dask mapper for study chunks
argtypes        argparse types; progress: progress lines for long commands
commands/       the subcommands of ``hyst-vsc``; cli: the command itself
"""

__version__ = "0.1.0"
