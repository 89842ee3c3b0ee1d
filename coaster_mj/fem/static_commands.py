"""Placeholder: this module's commands are added by its issue."""

import typer


def register(app: typer.Typer) -> None:
    """Add this module's commands to the ``fem`` group."""
