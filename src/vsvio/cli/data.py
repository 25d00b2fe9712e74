"""vsvio data commands (being written)."""
