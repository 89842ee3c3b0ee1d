"""The progress bar of ``simulate``: per configuration its simulated time and s along the track."""

from __future__ import annotations


class RideProgress:
    """A rich progress bar per configuration: simulated time and s along the track."""

    def __init__(self, configs, length: float):
        # rich imported here: a --quiet ride (and every pool worker) never draws a bar
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        # stderr: stdout carries the command's result (and --json)
        self.p = Progress(TextColumn("config {task.fields[config]}"), BarColumn(),
                          TextColumn("t = {task.fields[t]:6.1f} s  s = {task.fields[s]:6.1f} m"),
                          TimeElapsedColumn(), transient=False, console=Console(stderr=True))
        self.length = length
        self.tasks = {c: self.p.add_task("", total=length, config=c, t=0.0, s=0.0) for c in configs}
        self.start_s = {}
        self.p.start()

    def update(self, config, t, s):
        s0 = self.start_s.setdefault(config, s)
        done = (s - s0) % self.length if t > 1.0 else max(s - s0, 0.0)
        self.p.update(self.tasks[config], completed=done, t=t, s=s)

    def finish(self, config):
        self.p.update(self.tasks[config], completed=self.length)

    def stop(self):
        self.p.stop()
