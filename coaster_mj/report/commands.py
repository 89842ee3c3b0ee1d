"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""


from coaster_mj.errors import CoasterError


def pipeline() -> None:
    """Not implemented yet."""
    raise CoasterError("'pipeline' is not implemented yet")
