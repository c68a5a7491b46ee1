"""Progress reporting: a rich bar on a terminal, a few plain log lines otherwise."""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Callable, Iterator

log = logging.getLogger("uuvgrukf")


@contextlib.contextmanager
def progress(description: str, total: int, enabled: bool = True) -> Iterator[Callable[[int], None]]:
    """Yield ``update(done)``; shows a bar on a TTY, logs every 25 % otherwise."""
    if not enabled:
        yield lambda done: None
        return
    if sys.stdout.isatty():
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        with Progress(
            TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(), TimeRemainingColumn(), transient=False,
        ) as bar:
            task = bar.add_task(description, total=total)
            yield lambda done: bar.update(task, completed=done)
        return
    marks = {int(total * q) for q in (0.25, 0.5, 0.75)}
    state = {"last": 0}

    def update(done: int) -> None:
        hit = [m for m in marks if state["last"] < m <= done]
        if hit:
            log.info("%s: %d%%", description, round(100 * max(hit) / total))
        state["last"] = done

    yield update
    log.info("%s: done", description)
