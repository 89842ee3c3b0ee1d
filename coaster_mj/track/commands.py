"""CLI wrappers of this stage (placeholder until the stage's issue lands)."""

import typer

from coaster_mj.errors import CoasterError

app = typer.Typer(no_args_is_help=True)


@app.command("todo", hidden=True)
def _todo() -> None:
    raise CoasterError("this stage is not implemented yet")
