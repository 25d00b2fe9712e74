"""vsvio train commands (being written)."""
