"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""


from coaster_mj.errors import CoasterError


def accel() -> None:
    """Not implemented yet."""
    raise CoasterError("'accel' is not implemented yet")
