"""Recipes: the demo and the trained variants of the comparison, as the CLI and bench/ run them."""
