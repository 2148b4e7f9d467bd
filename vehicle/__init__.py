"""vehicle package (built in later issues; see README)."""
