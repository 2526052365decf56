"""f2f sim/panda."""
