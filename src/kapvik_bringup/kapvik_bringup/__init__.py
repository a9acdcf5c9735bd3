"""Bring-up of the Kapvik arm stack.

The kapvik CLI, the MCAP recorder and replay, plots and the simulation runner.
"""
