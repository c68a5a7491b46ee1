"""The report directory, all or nothing: built in a hidden temporary directory beside the target, renamed into
place at the end (an existing report is renamed aside, the new one renamed in, the old one deleted). On any
failure the temporary directory is removed and a previous report is left as it was.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path

from uuvgrukf.errors import UserError
from uuvgrukf.report.document import Doc, to_html
from uuvgrukf.report.figure_data import Plot
from uuvgrukf.report.tables import Table


class ReportDir:
    """A report being built in ``root`` (temporary); :func:`building` renames it onto ``target``."""

    def __init__(self, root: Path, target: Path):
        self.root, self.target = root, target
        self.written: list[str] = []  # figures/*.png and tables/*.csv, in the order written
        for sub in ("figures", "tables"):
            (root / sub).mkdir()

    def table(self, table: Table) -> str:
        rel = f"tables/{table.name}.csv"
        table.frame.to_csv(self.root / rel, index=False)
        self.written.append(rel)
        return rel

    def figure(self, plot: Plot) -> str:
        rel = f"figures/{plot.name}.png"
        plot.draw(self.root / rel, **plot.args)
        self.written.append(rel)
        return rel

    def write_document(self, doc: Doc, title: str) -> None:
        markdown = doc.markdown()
        (self.root / "report.md").write_text(markdown)
        (self.root / "report.html").write_text(to_html(markdown, self.root, title))


def _check_target(target: Path, inputs: Sequence[Path]) -> None:
    """Refuse a target whose replacement would delete evaluate results or somebody else's files."""
    resolved = target.resolve()
    for d in inputs:
        d = Path(d).resolve()
        if d == resolved or resolved in d.parents:
            raise UserError(f"{target}: the report directory would replace the results in {d}; choose another --out")
    if target.exists() and not target.is_dir():
        raise UserError(f"{target}: exists and is not a directory")
    if target.is_dir() and any(target.iterdir()) and not (target / "report.md").is_file():
        raise UserError(f"{target}: exists and is not a report directory (no report.md); choose another --out")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _make_parents(path: Path) -> list[Path]:
    """Create ``path``'s missing ancestors; return those created, deepest first."""
    missing = [p for p in [path, *path.parents] if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report directory {path}: {exc.strerror or exc}") from None
    return missing


def _swap(root: Path, target: Path) -> None:
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.{uuid.uuid4().hex[:8]}.old")
        os.rename(target, old)
    try:
        os.rename(root, target)
    except OSError:
        if old is not None:
            os.rename(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def building(target: Path, inputs: Sequence[Path]) -> Iterator[ReportDir]:
    """Yield a :class:`ReportDir` to fill; when the block succeeds it becomes ``target``."""
    target = Path(target)
    _check_target(target, inputs)
    created = _make_parents(target.parent)
    try:
        root = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent))
    except OSError as exc:
        raise UserError(f"cannot create report directory {target}: {exc.strerror or exc}") from None
    try:
        os.chmod(root, 0o777 & ~_umask())  # mkdtemp makes 0700; the report gets the usual permissions
        yield ReportDir(root, target)
        _swap(root, target)
    except BaseException as exc:
        shutil.rmtree(root, ignore_errors=True)
        for d in created:
            with contextlib.suppress(OSError):
                d.rmdir()
        if isinstance(exc, OSError):
            raise UserError(f"cannot write report {target}: {exc.strerror or exc}") from None
        raise
