"""Evaluation reports: summaries, tables and figures from the plain results dict."""
