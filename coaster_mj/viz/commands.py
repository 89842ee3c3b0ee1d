"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""


from coaster_mj.errors import CoasterError


def replay() -> None:
    """Not implemented yet."""
    raise CoasterError("'replay' is not implemented yet")
