"""vsvio model commands (being written)."""
