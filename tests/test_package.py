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
