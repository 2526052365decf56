"""f2f faults."""
