"""Ride simulation in MuJoCo: point-on-curve constraints, friction, drag, control, recording (thesis §2.3-§2.6)."""
