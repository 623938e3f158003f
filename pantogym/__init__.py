"""pantogym."""
