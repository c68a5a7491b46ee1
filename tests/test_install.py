"""The configs ship inside the installed package: a wheel, built without warnings and installed outside the
checkout, holds every config group and runs the pipeline (generate, train, evaluate scenario=yoyo)."""

import sys
import zipfile

from conftest import REPO, background

# build from a copy, so the test leaves no build/ folder in the checkout
COPY = ("import shutil, sys; from pathlib import Path; repo, src = Path(sys.argv[1]), Path(sys.argv[2]); src.mkdir()\n"
        "for name in ('pyproject.toml', 'README.md'): shutil.copy(repo / name, src / name)\n"
        "for pkg in ('uuvgrukf', 'conf'):\n"
        "    shutil.copytree(repo / pkg, src / pkg, ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))")
INSTALL = ("import glob, subprocess, sys; (wheel,) = glob.glob(sys.argv[1] + '/uuvgrukf-*.whl')\n"
           "subprocess.run([sys.executable, '-m', 'pip', 'install', '--no-deps', '-q', '--target', sys.argv[2], wheel],"
           " check=True)")
# the installed copy comes first on the path; dependencies come from this environment; run from a directory outside
# the checkout. The numpy loop, so that the installed copy does not compile the numba kernel afresh (40 s).
STAGE = ("import os; os.makedirs('elsewhere', exist_ok=True); os.chdir('elsewhere')\n"
         "import uuvgrukf, sys; assert 'site' in uuvgrukf.__file__, uuvgrukf.__file__\n"
         "from uuvgrukf.cli import main; main()")
STAGES = (("generate", "sim.backend=numpy"), ("train",),
          ("evaluate", "scenario=yoyo", "sim.backend=numpy", "hydra.run.dir=data/runs/yoyo", "evaluate.progress=false"))
# subprocesses only (pip, and the installed copy), so it runs from the session's start, beside the kernel's warm-up
WHEEL = background(
    __file__,
    [sys.executable, "-c", COPY, str(REPO), "{cwd}/src"],
    [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", "{cwd}/wheels", "{cwd}/src"],
    [sys.executable, "-c", INSTALL, "{cwd}/wheels", "{cwd}/site"],
    *(["env", "PYTHONPATH={cwd}/site", "PYTHONWARNINGS=ignore", sys.executable, "-c", STAGE, stage, "debug=tiny", *args]
      for stage, *args in STAGES),
    kind="argv", at_start=True,
)


def test_wheel_ships_conf_and_runs_outside_the_checkout():
    root, (_, build, *_) = WHEEL.result()  # every step exited 0: the pipeline ran from the installed copy
    # setuptools once warned "Package would be ignored" (40 lines) for every conf/<group> directory
    assert "would be ignored" not in build.stdout + build.stderr, build.stderr[-3000:]
    (wheel,) = (root / "wheels").glob("uuvgrukf-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    # every module ships (an editable install would otherwise hide a package missing from pyproject.toml)
    sources = {p.relative_to(REPO).as_posix() for p in (REPO / "uuvgrukf").rglob("*.py")
               if "__pycache__" not in p.parts}
    assert not sources - set(names), sorted(sources - set(names))
    # and every config file of every group, as uuvgrukf/conf/<group>/<option>.yaml
    configs = {"uuvgrukf/conf/" + p.relative_to(REPO / "conf").as_posix() for p in (REPO / "conf").rglob("*")
               if p.is_file() and "__pycache__" not in p.parts}
    assert len(configs) > 30 and "uuvgrukf/conf/hydra/launcher/slurm.yaml" in configs
    assert not configs - set(names), sorted(configs - set(names))
    work = root / "elsewhere"
    assert (work / "data" / "leader.parquet").exists() and (work / "data" / "models" / "gru.pt").exists()
    assert (work / "data" / "runs" / "yoyo" / "summary.json").exists()
    assert "kind: yoyo" in (work / "data" / "runs" / "yoyo" / "config.yaml").read_text()
