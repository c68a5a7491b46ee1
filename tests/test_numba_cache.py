"""numba's cache for the compiled loop (issue 17): a directory per hash of the files the kernel is built from, so
an edited layout never loads another version's machine code, and one that a read-only install with a read-only
home can still use.

Each check runs a copy of the package in a fresh process (numba picks a function's cache directory when it
decorates it, once per process); only decorating, not compiling, is needed to see which directory it picked.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba.core.config
import pytest

import uuvgrukf
from uuvgrukf import runtime
from uuvgrukf.sim import KERNEL_CACHE, KERNEL_SOURCES

PACKAGE = Path(uuvgrukf.__file__).parent
PROBE = """
import json, sys, uuvgrukf, uuvgrukf.sim as sim
from uuvgrukf.sim import kernels_nb
{extra}
print(json.dumps({{"package": uuvgrukf.__file__, "key": str(getattr(sim, "KERNEL_CACHE", None)),
                  "used": kernels_nb.kernel(True, False).stats.cache_path}}))
"""


@pytest.fixture
def copy(tmp_path) -> Path:
    """A copy of the package's sources (no caches) to import instead of the checkout."""
    shutil.copytree(PACKAGE, tmp_path / "site" / "uuvgrukf", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path / "site"


def probe(site: Path, extra: str = "", **env: str) -> dict:
    """In a fresh process importing the package at ``site``: the directory :mod:`uuvgrukf.sim` chose ("key"), the
    one numba gave the kernel ("used"), and stderr."""
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    out = subprocess.run([sys.executable, "-B", "-c", PROBE.format(extra=extra)], cwd=site, capture_output=True,
                         text=True, timeout=120, env={**base, "PYTHONPATH": str(site), **env})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.splitlines()[-1])
    assert Path(got["package"]).is_relative_to(site), got  # the copy, not the checkout
    return {**got, "stderr": out.stderr}


def swap_ctrl_fields(site: Path) -> None:
    """Swap h and beta in the controller's layout: two floats, so numba's own key (class name, field types) stays.
    (Not c1 and k: the control law reads only their sum.)"""
    fast = site / "uuvgrukf" / "sim" / "fast.py"
    src = fast.read_text()
    assert '"Ctrl", "c1 k h beta ' in src
    fast.write_text(src.replace('"Ctrl", "c1 k h beta ', '"Ctrl", "c1 k beta h '))


def test_an_edited_layout_or_kernel_gets_a_cache_of_its_own(copy):
    first = probe(copy)
    assert Path(first["used"]).is_relative_to(first["key"])
    assert probe(copy)["used"] == first["used"]  # the same sources find their cache again
    swap_ctrl_fields(copy)
    swapped = probe(copy)
    assert Path(swapped["used"]).is_relative_to(swapped["key"]) and swapped["used"] != first["used"]
    kernel = copy / "uuvgrukf" / "sim" / "kernels_nb.py"
    kernel.write_text(kernel.read_text() + "\n# an edit\n")
    assert probe(copy)["used"] not in (first["used"], swapped["used"])


def test_numba_imported_first_still_gets_the_keyed_cache(copy):
    plain = probe(copy)
    early = subprocess.run([sys.executable, "-B", "-c", "import numba; " + PROBE.format(extra="")], cwd=copy,
                           capture_output=True, text=True, timeout=120,
                           env={**{k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"},
                                "PYTHONPATH": str(copy)})
    assert early.returncode == 0, early.stderr
    assert json.loads(early.stdout.splitlines()[-1])["used"] == plain["used"]


def test_numba_cache_dir_is_the_base_of_the_keyed_one(copy, tmp_path):
    got = probe(copy, NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    assert Path(got["key"]).parent == tmp_path / "mine" and Path(got["used"]).is_relative_to(got["key"])


def test_read_only_install_and_home_fall_back_to_the_temporary_directory(copy, tmp_path):
    """The install's ``__pycache__`` and the home directory cannot take a directory (a file stands where each
    would go: root ignores permission bits); the kernel's functions still cache, in $TMPDIR, with one warning."""
    (copy / "uuvgrukf" / "sim" / "__pycache__").write_text("")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    got = probe(copy, extra="kernels_nb.wrap(1.0)", HOME=str(blocker / "home"), XDG_CACHE_HOME=str(blocker / "xdg"),
                TMPDIR=str(tmp))
    assert Path(got["used"]).is_relative_to(tmp / f"uuvgrukf-{os.getuid()}")
    assert list(Path(got["used"]).glob("kernels_nb.wrap-*.nbi")), "nothing was cached"
    warnings = [line for line in got["stderr"].splitlines() if "numba cache" in line]
    assert len(warnings) == 1 and str(tmp) in warnings[0], got["stderr"]


def test_a_temporary_directory_shared_with_others_is_refused(tmp_path):
    shared = tmp_path / "uuvgrukf-0"
    shared.mkdir()
    shared.chmod(0o777)
    assert not runtime._writable(shared / "numba-key", private=True)
    shared.chmod(0o700)
    assert runtime._writable(shared / "numba-key", private=True)


def test_directories_of_other_versions_unused_for_a_day_are_removed(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(numba.core.config, "CACHE_DIR", numba.core.config.CACHE_DIR)  # restored afterwards
    source = tmp_path / "pkg" / "kernel.py"
    source.parent.mkdir()
    source.write_text("x = 1\n")
    cache = source.parent / "__pycache__"
    old, recent, other = cache / "numba-0123456789abcdef", cache / "numba-fedcba9876543210", cache / "numba-mine"
    for d in (old, recent, other):
        d.mkdir(parents=True)
    day = time.time() - 86400 - 60
    os.utime(old, (day, day))
    os.utime(other, (day, day))
    got = runtime.use_kernel_cache([source])
    assert got == cache / f"numba-{runtime.kernel_cache_key([source])}"
    assert str(got) == numba.core.config.CACHE_DIR
    assert not old.exists() and recent.exists() and other.exists()


def test_the_key_covers_every_package_file_the_kernel_reads():
    """The kernel's globals from this package, and the argument layouts (namedtuples) the driver passes, are
    defined in KERNEL_SOURCES, so an edit to any of them changes the key."""
    from uuvgrukf.sim import fast, kernels_nb

    listed = {p.resolve() for p in KERNEL_SOURCES}

    def source(obj) -> Path | None:
        name = getattr(getattr(obj, "py_func", obj), "__module__", None) or getattr(obj, "__name__", "")
        module = sys.modules.get(name) if isinstance(name, str) and name.startswith("uuvgrukf") else None
        return Path(module.__file__).resolve() if module is not None else None

    readers = [v for v in vars(kernels_nb).values() if not isinstance(v, int | float | str | bool)]
    layouts = [v for v in vars(fast).values() if isinstance(v, type) and issubclass(v, tuple) and
               hasattr(v, "_fields")]
    assert len(layouts) >= 8
    files = {source(v) for v in readers + layouts} - {None}
    assert files <= listed, files - listed
    assert Path(KERNEL_CACHE).name.endswith(runtime.kernel_cache_key(KERNEL_SOURCES))


@pytest.mark.slow
def test_a_swapped_layout_recompiles_and_reads_the_fields_by_name(copy):
    """End to end (two cold compiles, minutes): the same tiny run before and after swapping h and beta in the
    layout. A stale kernel would read the fields by position and repeat the first run's numbers."""
    run = ("import numpy as np; from dataclasses import replace; from uuvgrukf.config import Config;"
           "from uuvgrukf.stages.evaluate import simulate; c = Config();"
           "c = replace(c, scenario=replace(c.scenario, duration_s=5.0),"
           " evaluate=replace(c.evaluate, estimators=['ideal'], episodes=1, progress=False));"
           "print(repr(float(simulate(c, show_progress=False)[0].u_lin.sum())))")

    def u_sum() -> str:
        env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}, "PYTHONPATH": str(copy)}
        out = subprocess.run([sys.executable, "-B", "-c", run], cwd=copy, capture_output=True, text=True,
                             timeout=600, env=env)
        assert out.returncode == 0, out.stderr
        return out.stdout.splitlines()[-1]

    before = u_sum()
    swap_ctrl_fields(copy)  # Ctrl(...) is built by position: the kernel's C.h now holds beta (3.5 -> 0.05)
    assert u_sum() != before
