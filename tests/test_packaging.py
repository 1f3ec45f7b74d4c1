"""The wheel: built from a copy of the working tree, installed into a fresh virtual
environment, used from a folder outside the repository.

The fresh environment reuses the dependencies (casadi, numpy, control, ...) of the test
environment through a path line in a ``.pth`` file (the path is put on ``sys.path``, the
``.pth`` files found there are not run, so the test environment's editable install of hera is
not active), so nothing is downloaded; hera itself comes only from the wheel. The wheel is
built without build isolation when setuptools >= 77 and wheel are installed (``pip install
-e '.[test]'`` installs them), else pip fetches them from the package index; the build's
output is kept beside the wheel (``build.log``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ["pyproject.toml", "README.md", "LICENSE", "hera_sym", "hera_gains", "hera_study",
           "tables"]
ARGO_HERA = "hera[cli]==7.1.0"  # PyPI's hera (Argo Workflows' SDK): distribution, package, command
SKIP = shutil.ignore_patterns("__pycache__", "*.pyc", ".*", "*.egg-info", "build")


def _can_build_offline():
    try:
        import setuptools
        import wheel  # noqa: F401
    except ImportError:
        return False
    return int(setuptools.__version__.split(".")[0]) >= 77  # the SPDX license (PEP 639)


def _run(cmd, cwd, env=None, timeout=300):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel path, environment folder, a work folder outside the repository, env vars)."""
    base = tmp_path_factory.mktemp("packaging")
    src = base / "src"  # a copy: building writes build/ and *.egg-info beside the sources
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=SKIP)
        elif path.exists():
            shutil.copy2(path, src / name)
    dist = base / "dist"
    build = [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", dist, src]
    if _can_build_offline():
        build.insert(5, "--no-build-isolation")
    proc = _run(build, cwd=base)
    (whl,) = dist.glob("hera_sym-*.whl")
    (dist / "build.log").write_text(proc.stdout + proc.stderr)  # what the build printed

    env_dir = base / "env"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip",
          env_dir], cwd=base)
    py = env_dir / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=base).stdout.strip())
    (site / "zz_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(PYTHONNOUSERSITE="1", HERA_CACHE=str(base / "cache"))
    _run([py, "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed", whl],
         cwd=base, env=env)
    work = base / "elsewhere"
    work.mkdir()
    return whl, env_dir, work, env


def test_wheel_contains_the_bundled_dataset(installed):
    whl = installed[0]
    names = set(zipfile.ZipFile(whl).namelist())
    data = "hera_sym/bundled/uera/"
    for name in ("aircraft.toml", "aero_lift.csv", "thrust.csv", "envelope_stall_speed.csv",
                 "gains/K_thetaP.csv", "gains/records.json", "gains/gains.mat",
                 "controller.toml"):
        assert data + name in names, name
    assert "hera_sym/bundled/scenarios/mission.toml" in names
    assert "hera_sym/bundled/studies/hybridization.toml" in names
    assert "hera_sym/cli/main.py" in names and "hera_gains/cli.py" in names
    assert "hera_sym/export/fmu_c/fmi2_model_exchange.c" in names
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"hera_sym", "hera_gains", "hera_study"}  # no other (no hera, no tables)
    meta = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    points = zipfile.ZipFile(whl).read(meta).decode()
    assert "hera-sym = hera_sym.cli.main:main" in points
    assert "gains = hera_gains.cli:COMMAND" in points
    assert "study = hera_study.cli:COMMAND" in points


def test_the_build_warns_of_nothing(installed):
    """setuptools warns of nothing: the license an SPDX expression (a TOML table is
    deprecated), every data folder a listed package (else one warning each)."""
    log = installed[0].with_name("build.log").read_text()
    assert "running bdist_wheel" in log  # the backend's own output is there to be read
    warned = [ln.strip() for ln in log.splitlines() if "Warning: " in ln]
    assert warned == [], warned[:3]


def test_the_wheel_ships_no_table_generator(installed):
    """tables/generate_uera.py writes the repository's tables: not a module of the installed
    package (hera_sym.bundled.generate_uera, whose default --out was the installed folder)."""
    whl = installed[0]
    names = zipfile.ZipFile(whl).namelist()
    assert [n for n in names if n.startswith("hera_sym/bundled/") and n.endswith(".py")] == []
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    assert "License-Expression: BSD-3-Clause" in zipfile.ZipFile(whl).read(meta).decode()


def test_installed_hera_sym_trim_json(installed):
    _, env_dir, work, env = installed
    proc = _run([env_dir / "bin" / "hera-sym", "trim", "--speed", "100", "--altitude", "3000",
                 "--json"], cwd=work, env=env)
    res = json.loads(proc.stdout)
    assert res["speed_mps"] == 100.0 and res["altitude_m"] == 3000.0
    assert 0.0 < res["throttle"] < 1.0
    assert res["residual_norm"] < 1e-9
    assert 0.0 < res["alpha_deg"] < 15.0 and res["thrust_n"] > 0
    assert list(work.iterdir()) == []  # nothing written where it ran


def test_installed_import_reads_the_packaged_data(installed):
    _, env_dir, work, env = installed
    code = """
import json
import hera_sym, hera_gains, hera_sym.cli.main
from hera_study.definition import load_study
from hera_sym.model.data import DEFAULT_DATASET
from hera_sym.control.gain_schedule import load_gain_schedule
from hera_sym.analysis.trim import trim
ac = hera_sym.Aircraft.load()
op = trim(ac, speed=120.0, altitude=5000.0, mass=26000.0)
ts = load_gain_schedule()
print(json.dumps({"modules": [hera_sym.__file__, hera_gains.__file__,
                              hera_sym.cli.main.__file__],
                  "dataset": str(DEFAULT_DATASET), "throttle": op.throttle,
                  "study_designs": len(load_study(quick=True).designs),
                  "K_thetaP": float(ts("K_thetaP", 120.0, 5000.0))}))
"""
    res = json.loads(_run([env_dir / "bin" / "python", "-c", code], cwd=work,
                          env=env).stdout)
    site = str(env_dir.resolve())
    for path in res["modules"] + [res["dataset"]]:
        assert Path(path).resolve().as_posix().startswith(site), path  # not the repository
    assert res["dataset"].endswith("hera_sym/bundled/uera")
    assert 0.0 < res["throttle"] < 1.0 and res["K_thetaP"] > 0
    assert res["study_designs"] == 3  # the shipped study file, read from the wheel


def test_installed_hera_sim_reads_the_packaged_scenarios(installed):
    """The shipped scenarios and controller defaults come from the wheel; the results go
    where the user says."""
    _, env_dir, work, env = installed
    out = work.parent / "sim_out"
    proc = _run([env_dir / "bin" / "hera-sym", "sim", "decoupling-altitude", "--json", "--out",
                 out], cwd=work, env=env)
    res = json.loads(proc.stdout)
    assert res["scenario"] == "decoupling-altitude" and res["nonsmooth_ops"] == 0
    assert abs(res["final_altitude_m"] - 3010.0) < 0.2
    assert (out / "timeseries.csv").is_file()
    assert list(work.iterdir()) == []


def test_installed_hera_fmu_builds_from_the_wheel(installed):
    """The FMU's C wrapper ships in the wheel; the export writes only the file it is given."""
    _, env_dir, work, env = installed
    out = work.parent / "plant.fmu"
    _run([env_dir / "bin" / "hera-sym", "fmu", "--what", "plant", "--out", out], cwd=work, env=env)
    names = set(zipfile.ZipFile(out).namelist())
    assert "modelDescription.xml" in names
    assert any(n.startswith("binaries/linux64/") and n.endswith(".so") for n in names)
    assert any(n.startswith("sources/") and n.endswith(".c") for n in names)
    assert list(work.iterdir()) == []


def test_argo_hera_and_hera_sym_install_side_by_side(installed, tmp_path):
    """Argo Workflows' ``hera`` 7.1.0 from the package index, then hera-sym's wheel, into one
    fresh environment: both import, both commands run, neither replaced a file of the other."""
    whl, _, work, env = installed
    env_dir = tmp_path / "both"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", env_dir], cwd=tmp_path)
    py = env_dir / "bin" / "python"
    _run([py, "-m", "pip", "install", "-q", ARGO_HERA], cwd=tmp_path, env=env, timeout=600)
    argo_files = {p.relative_to(env_dir) for p in (env_dir / "bin").iterdir()}
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=tmp_path).stdout.strip())
    # hera-sym's dependencies from the test environment (after Argo's own, which pip installed)
    (site / "zz_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([py, "-m", "pip", "install", "-q", "--no-deps", whl], cwd=tmp_path, env=env)
    assert argo_files <= {p.relative_to(env_dir) for p in (env_dir / "bin").iterdir()}
    code = """
import json, importlib.metadata as md
import hera, hera.workflows, hera_sym, hera_gains
from hera.workflows import Steps, Workflow, script
print(json.dumps({"hera": hera.__file__, "hera_sym": hera_sym.__file__,
                  "versions": [md.version("hera"), md.version("hera-sym")],
                  "workflow": Workflow(name="w").name}))
"""
    res = json.loads(_run([py, "-c", code], cwd=work, env=env).stdout)
    assert res["versions"] == ["7.1.0", "0.1.0"] and res["workflow"] == "w"
    assert Path(res["hera"]).parent.name == "hera" and Path(res["hera_sym"]).parent.name == \
        "hera_sym"
    argo = _run([env_dir / "bin" / "hera", "--help"], cwd=work, env=env)
    assert "hera-sym" not in argo.stdout and "usage" in argo.stdout.lower()
    ours = _run([env_dir / "bin" / "hera-sym", "trim", "--speed", "100", "--altitude", "3000",
                 "--json"], cwd=work, env=env)
    assert json.loads(ours.stdout)["residual_norm"] < 1e-9
    assert list(work.iterdir()) == []
