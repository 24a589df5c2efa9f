"""planners package (in progress)."""
