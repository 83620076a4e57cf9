"""Metrics shared by label quality and model evaluation (architecture section 7), implemented once."""
