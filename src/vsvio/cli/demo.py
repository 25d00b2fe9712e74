"""vsvio demo commands (being written)."""
