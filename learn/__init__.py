"""f2f learn."""
