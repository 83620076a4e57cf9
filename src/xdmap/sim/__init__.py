"""The synthetic city and its sensors (DESIGN section 4)."""
