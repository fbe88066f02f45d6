"""What several test packages share: importable as `support` (pytest's pythonpath is tests/)."""
