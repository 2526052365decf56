"""f2f learn/models."""
