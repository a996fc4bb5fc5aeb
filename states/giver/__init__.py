"""The giver's phase states."""
