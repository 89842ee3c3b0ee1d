"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""


from coaster_mj.errors import CoasterError


def loadcases() -> None:
    """Not implemented yet."""
    raise CoasterError("'loadcases' is not implemented yet")
