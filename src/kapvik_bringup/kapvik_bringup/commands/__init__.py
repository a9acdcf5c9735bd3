"""Subcommands of the `kapvik` CLI, one module per area (see kapvik_bringup.cli)."""
