"""estimators package (built in later issues; see README)."""
