"""Test helpers shared across the suite (not a test module)."""
