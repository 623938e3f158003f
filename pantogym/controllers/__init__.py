"""Classical controllers on the env observation, and the linear design model (python-control is imported here only)."""
