"""Subcommands of ``hyst-vsc`` that are not nodes: each module has ``main(argv) -> int``."""
