"""Camera instance detectors of poles, traffic lights and traffic signs, and their table."""
