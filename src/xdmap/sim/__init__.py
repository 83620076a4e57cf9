"""The synthetic city and its sensors (architecture section 4)."""
