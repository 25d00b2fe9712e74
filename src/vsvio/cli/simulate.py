"""vsvio simulate commands (being written)."""
