"""hardware package (in progress)."""
