"""The receiver's phase states."""
