"""Metrics shared by label quality and model evaluation (DESIGN section 7), implemented once."""
