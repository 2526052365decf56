"""f2f sim/forest."""
