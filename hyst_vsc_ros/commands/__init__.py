"""Subcommands of ``hyst-vsc`` that are not nodes: each module has ``main(argv) -> int``.

Modules
-------
bringup       plant, actuator and controller as three processes (like a launch file)
processes     the child processes of ``bringup``: start, watch, stop, say why one ended
domain        a free ROS domain for ``bringup`` when ``ROS_DOMAIN_ID`` is not set
simulate      the run of a parameter file, offline
figures       the paper's figures from an offline run
sweep         Monte Carlo over the uncertainty boxes
certify       the robustness certificate over the box
design_map    final error, settling time, chattering and effort over a (λ, ε) grid
excite        an identification input, and the actuator's answer
identify      hysteresis parameters and box from data
identify_plant  a plant's parameters and box from a record of it
plot_loop     the hysteresis characteristic and exact paths
play          republish a log with its timing (the ``player`` node's command line)
report        metrics, plots and a JSON summary of a run log
resim         re-simulate a log (the work is :mod:`hyst_vsc_ros.studies.resim`)
resim_output  the table, ``resim.json`` and the plot of ``resim``
limits        what a command may start: sizes bounded by the parameter table and memory
_common       what the subcommands share: the one-line error parser, ``--set``, outputs

``hyst-vsc record`` is :mod:`hyst_vsc_ros.nodes.recorder_node`.
"""
