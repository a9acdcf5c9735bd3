"""100 Hz computed-torque controller of the Kapvik arm."""
