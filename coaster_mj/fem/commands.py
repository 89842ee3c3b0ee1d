"""``coaster-mj fem ...``: the beam FE commands.

Static analysis and the CalculiX export live in ``static_commands``; modal, transient and
fatigue in ``dynamics_commands``. Each module adds its commands to this group.
"""

import typer

from coaster_mj.fem import dynamics_commands, static_commands

app = typer.Typer(no_args_is_help=True)
static_commands.register(app)
dynamics_commands.register(app)
