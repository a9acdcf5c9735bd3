"""Bring-up of the Kapvik arm stack: the kapvik CLI and the scenario runner (sim)."""
