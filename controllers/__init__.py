"""controllers package (built in later issues; see README)."""
