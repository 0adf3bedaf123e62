"""Led drivers."""
