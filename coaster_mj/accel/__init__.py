"""Passenger accelerations against EN 13814 (thesis §2.7, App. I)."""
