"""Input/output: MCAP logs and YAML configs (no control math here).

Bags: ``bag`` writes them, ``bag_reader`` reads them (through ``bag_index`` for complete
files, ``bag_recovery`` for cut-short ones, ``bag_file`` for what both share), ``cdr``
decodes and builds messages, ``bag_directory`` owns the files on disk, ``qos`` the QoS
profiles stored with each topic, ``yaml_dump`` writes rosbag2's YAML, ``errors`` the
:class:`~.errors.BagError` they all raise.
Runs: ``runlog`` (the run-log layout on top of a bag), ``yaml_config`` (parameter files).
"""
