"""f2f datagen."""
