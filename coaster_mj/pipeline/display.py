"""Rich live progress for the pipeline: one line per stage with its state and time."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from coaster_mj.pipeline.graph import Stage
from coaster_mj.pipeline.runner import Reporter, StageResult

_STYLE = {"done": "green", "skipped": "cyan", "failed": "bold red", "blocked": "yellow",
          "interrupted": "yellow"}


class RichReporter(Reporter):
    """A task per stage; adapters may report a fraction and a short text (e.g. sim time)."""

    def __init__(self, stages: list[Stage], console: Console | None = None):
        super().__init__()
        self.console = console or Console(stderr=True)
        self.progress = Progress(SpinnerColumn(), TextColumn("{task.description:<10}"),
                                 BarColumn(bar_width=24), TextColumn("{task.fields[state]}"),
                                 TimeElapsedColumn(), console=self.console, transient=False)
        self.tasks = {s.name: self.progress.add_task(s.name, total=1.0, state="[dim]waiting",
                                                     start=False) for s in stages}

    def __enter__(self):
        self.progress.start()
        return self

    def __exit__(self, *exc):
        self.progress.stop()
        return False

    def start(self, stage: Stage):
        task = self.tasks[stage.name]
        self.progress.start_task(task)
        self.progress.update(task, state="running", completed=0.0)

        def update(frac: float | None, text: str) -> None:
            kw = {"state": f"running {text}".strip()}
            if frac is not None:
                kw["completed"] = max(0.0, min(1.0, frac))
            self.progress.update(task, **kw)

        return update

    def finish(self, stage: Stage, result: StageResult) -> None:
        task = self.tasks[stage.name]
        self.progress.start_task(task)  # a skipped or blocked stage was never started
        style = _STYLE.get(result.status, "white")
        state = f"[{style}]{result.status}"
        if result.status == "done" and result.wall_s is not None:
            state += f" {result.wall_s:.1f} s"
        if result.status in ("failed", "blocked"):
            state += f": {result.message}"
        self.progress.update(task, state=state, completed=1.0)
        self.progress.stop_task(task)
