"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""


from coaster_mj.errors import CoasterError


def simulate() -> None:
    """Not implemented yet."""
    raise CoasterError("'simulate' is not implemented yet")
