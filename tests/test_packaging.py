"""Release hygiene: one version, ``python -m mdpkit``, and wheels that install and work.

The fast checks run in the default suite. The build check (``python -m build``, then a wheel
and an sdist each installed in a clean virtual environment and smoke-tested) takes a few
minutes, so it runs only with ``MDPKIT_TEST_PACKAGING=1`` (``.ci/lint`` sets it).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import subprocess
import sys
import tarfile
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

import mdpkit

REPO = Path(__file__).resolve().parents[1]
SHARED_POMDP = REPO.parent / "shared" / "data" / "pomdp"
#: Extensions of model files of restrictive licence that must never ship in the package.
MODEL_SUFFIXES = (".pomdp", ".mdp")
SMOKE = (
    "import mdpkit, mdpkit.io; from mdpkit import worlds; "
    "sol = mdpkit.solve(worlds.lab('stochastic')); "
    "assert sol.policy.shape == (16,) and sol.residual < 1e-6; "
    "assert hasattr(mdpkit.io, 'from_mdptoolbox'); print(mdpkit.__version__)"
)


def test_version_is_kept_in_one_place():
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "mdpkit.__version__"
    assert importlib.metadata.version("mdpkit") == mdpkit.__version__


def test_python_dash_m_runs_the_command_line():
    run = subprocess.run(
        [sys.executable, "-m", "mdpkit", "--version"], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"mdpkit {mdpkit.__version__}"
    bad = subprocess.run(
        [sys.executable, "-m", "mdpkit", "solve", "no-such-world"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stderr.startswith("mdpkit solve: error:") and "Traceback" not in bad.stderr


def _shared_digests() -> set[str]:
    if not SHARED_POMDP.is_dir():
        return set()
    return {
        hashlib.sha256(p.read_bytes()).hexdigest()
        for p in SHARED_POMDP.iterdir()
        if p.suffix.lower() in MODEL_SUFFIXES
    }


def _forbidden(name: str, data: bytes, digests: set[str]) -> bool:
    return name.lower().endswith(MODEL_SUFFIXES) or hashlib.sha256(data).hexdigest() in digests


def test_no_model_files_in_the_package_source():
    digests = _shared_digests()
    found = [
        str(p.relative_to(REPO))
        for p in (REPO / "src").rglob("*")
        if p.is_file() and _forbidden(p.name, p.read_bytes(), digests)
    ]
    assert found == []


def _venv_python(folder: Path) -> Path:
    venv.EnvBuilder(with_pip=True, clear=True).create(folder)
    return folder / ("Scripts" if os.name == "nt" else "bin") / "python"


def _smoke(python: Path, artifact: Path, cwd: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", str(artifact)], check=True, cwd=cwd, env=env
    )
    out = subprocess.run(
        [str(python), "-c", SMOKE], check=True, capture_output=True, text=True, cwd=cwd, env=env
    )
    assert out.stdout.strip() == mdpkit.__version__
    cli = subprocess.run(
        [str(python), "-m", "mdpkit", "solve", "deterministic", "--json"],
        check=True,
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
    )
    assert '"policy"' in cli.stdout


@pytest.mark.skipif(
    os.environ.get("MDPKIT_TEST_PACKAGING") != "1",
    reason="builds and installs the package in clean venvs (minutes); set MDPKIT_TEST_PACKAGING=1",
)
def test_wheel_and_sdist_install_in_a_clean_venv(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "build", "--outdir", str(dist), str(REPO)],
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("mdpkit-*.whl")
    (sdist,) = dist.glob("mdpkit-*.tar.gz")
    assert wheel.name.startswith(f"mdpkit-{mdpkit.__version__}-")
    digests = _shared_digests()
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        assert "mdpkit/py.typed" in names and "mdpkit/__main__.py" in names
        assert [n for n in names if _forbidden(n, zf.read(n), digests)] == []
    with tarfile.open(sdist) as tf:
        members = [m for m in tf.getmembers() if m.isfile()]
        bad = [
            m.name
            for m in members
            if _forbidden(m.name, tf.extractfile(m).read(), digests)  # type: ignore[union-attr]
        ]
        assert bad == []
    for artifact in (wheel, sdist):
        folder = tmp_path / f"venv-{artifact.suffix.strip('.')}"
        _smoke(_venv_python(folder), artifact, tmp_path)


def test_the_api_reference_lists_every_public_name(tmp_path):
    """``docs/_apigen.py`` writes a page entry for every name in every public ``__all__``."""
    import importlib
    import importlib.util
    import inspect

    spec = importlib.util.spec_from_file_location("_apigen", REPO / "docs" / "_apigen.py")
    assert spec is not None and spec.loader is not None
    apigen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(apigen)
    pages = apigen.write(tmp_path)
    text = "\n".join((tmp_path / f"{p}.rst").read_text(encoding="utf-8") for p in pages)
    documented = {line.split("::")[-1].strip().rsplit(".", 1)[-1] for line in text.splitlines()}
    documented |= {line.strip() for line in text.splitlines()}
    missing = []
    for name, _ in apigen.NAMESPACES:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        for member in module.__all__:
            if not inspect.ismodule(getattr(module, member)) and member not in documented:
                missing.append(f"{name}.{member}")
    assert missing == []
    assert "mdpkit-io" in pages and "from_mdptoolbox" in text
