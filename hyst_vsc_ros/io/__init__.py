"""Input/output: this package's run logs and parameter files on top of the bag format.

Modules
-------
bag/             ROS 2 bags (rosbag2 layout, MCAP, CDR) that know nothing of this package
runlog           the run-log layout on a bag: writing an offline run, reading any run back
pairing          the controller's commands paired with the actuator states that answered
playback         when a replayed message goes out (the player's schedule, without ROS)
measurements     actuator records (t, v, u) from a CSV file or a run log, written as both
yaml_config      ROS 2 parameter files read as rcl reads them, every key checked
joint_state_cdr  one joint's sample read straight from a JointState's CDR bytes
claims           outputs claimed by one command at a time (a lock per output path)
"""
