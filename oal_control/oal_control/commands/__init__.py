"""Subcommands this package contributes to the `oal` tool (one module each)."""
