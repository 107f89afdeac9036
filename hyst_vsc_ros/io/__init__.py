"""Input/output: MCAP logs and YAML configs (no control math here)."""
