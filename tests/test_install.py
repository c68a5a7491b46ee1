"""The configs ship inside the installed package: a wheel installed outside the checkout runs a stage."""

import os
import shutil
import subprocess
import sys
import zipfile

from conftest import REPO


def test_wheel_ships_conf_and_runs_outside_the_checkout(tmp_path):
    src = tmp_path / "src"  # build from a copy, so the test leaves no build/ folder in the checkout
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    for pkg in ("uuvgrukf", "conf"):
        shutil.copytree(REPO / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(wheels), str(src)], check=True, capture_output=True)
    (wheel,) = wheels.glob("uuvgrukf-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    # every module ships (an editable install would otherwise hide a package missing from pyproject.toml)
    sources = {p.relative_to(REPO).as_posix() for p in (REPO / "uuvgrukf").rglob("*.py")
               if "__pycache__" not in p.parts}
    assert not sources - set(names), sorted(sources - set(names))
    for cfg in ("uuvgrukf/conf/evaluate.yaml", "uuvgrukf/conf/channel/bernoulli.yaml",
                "uuvgrukf/conf/debug/tiny.yaml", "uuvgrukf/conf/experiment/paper.yaml"):
        assert cfg in names, cfg
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    # the installed copy comes first on the path; dependencies come from this environment
    env = {**os.environ, "PYTHONPATH": str(target)}
    code = ("import uuvgrukf, sys; assert 'site' in uuvgrukf.__file__, uuvgrukf.__file__\n"
            "from uuvgrukf.cli import main; main()")
    proc = subprocess.run([sys.executable, "-c", code, "generate", "debug=tiny", "generate.episodes=2",
                           "scenario.duration_s=30"], cwd=work, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (work / "data" / "leader.parquet").exists()
