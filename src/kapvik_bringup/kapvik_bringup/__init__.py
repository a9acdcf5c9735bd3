"""Bring-up of the Kapvik arm stack: the kapvik CLI, the MCAP recorder and replay, and the simulation runner."""
