"""rclpy nodes: thin wrappers around :mod:`hyst_vsc_ros.core`, one node a file.

Modules
-------
plant_node       ``plant``: the TRUE plant; publishes its state (and, in sim mode, /clock)
actuator_node    ``actuator``: the TRUE extended-hysteresis actuator
controller_node  ``controller``: the sliding-mode law (nominal models and bounds only)
recorder_node    ``recorder``: a run's topics into a ROS 2 bag (``hyst-vsc record``)
player_node      ``player``: a log's topics republished with their timing
exciter_node     ``exciter``: the identification input on the actuator's command topic
sim_container    ``sim_container``: the three nodes (and the recorder) in one process (either clock)
spin             the body of every node's ``main``: init, executor, signals, exit codes
parameters       node parameters from the parameter table: descriptors, live-change guards
run_parameters   the run's configuration as the recorder captures it
start_gate       the start handshake: a node takes part once its outputs reach readers
acks             the last samples' acknowledgements awaited without blocking the executor
graph_guard      one system per graph: a second system on the trusted names is noticed
messages         message types and header stamps of recorded topics
qos              QoS profiles of the run topics
ros_args         a node's command line checked before rclpy sees it
scheduling       real-time scheduling (``rt_priority``)
timing           timer-period statistics of a node
fastdds_shm      half-created Fast DDS shared-memory segments found and removed
"""
