"""pantogym as a research benchmark: named tasks, the evaluation protocol and its statistics."""
