"""Packaging: what the wheel lists is what the source tree holds."""

import pytest

from .conftest import ROOT

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11


def test_wheel_lists_every_subpackage():
    """pyproject lists the packages by hand (configs/ ships as `mobivio_configs`);
    a new subpackage missing from the list would be left out of the wheel."""
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("frontend", "backend")
        for p in (ROOT / top).rglob("*.py")
        if "__pycache__" not in p.parts
    }
    assert set(conf["packages"]) == on_disk | {"mobivio_configs"}
    assert conf["package-dir"] == {"mobivio_configs": "configs"}
    shipped = {p.parent.name for p in (ROOT / "configs").glob("*/*.yaml")}
    assert shipped >= {"devices", "sim", "experiments"}
    assert conf["package-data"]["mobivio_configs"] == ["*/*.yaml"]


def test_the_frontend_process_imports_no_gtsam():
    """The spawned frontend child imports its target's module: it must not pull in
    GTSAM and the backend (~0.2 s of the child's start, on the run's critical
    path)."""
    import subprocess
    import sys

    code = (
        "import sys, frontend.tracking.worker; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('gtsam', 'backend')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
