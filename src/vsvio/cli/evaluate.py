"""vsvio evaluate commands (being written)."""
