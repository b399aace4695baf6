"""The page works with no internet: everything it loads is served by aicd web from the
package, and the package data globs of pyproject.toml carry every static file."""

from __future__ import annotations

import fnmatch
import re
import tomllib
from pathlib import Path

import aicd.web
from aicd.web.app import STATIC_DIR

ROOT = Path(__file__).resolve().parents[2]
PKG = Path(aicd.web.__file__).resolve().parent.parent  # aicd/


def test_every_static_file_is_package_data() -> None:
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]["aicd"]
    files = [p for p in STATIC_DIR.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {
        "index.html",
        "app.js",
        "scope.js",
        "style.css",
        "uPlot.LICENSE",
    }
    for p in files:
        rel = p.relative_to(PKG).as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in globs), f"{rel} is not in package-data"


def test_the_page_loads_nothing_from_elsewhere() -> None:
    html = (STATIC_DIR / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert refs, "no script or style references found"
    for ref in refs:
        assert ref.startswith(("/static/", "data:")), f"index.html loads {ref}"
    for name in ("app.js", "scope.js", "style.css"):
        text = (STATIC_DIR / name).read_text()
        assert not re.search(r"https?://|url\(", text), f"{name} refers to another host"
    licence = (STATIC_DIR / "vendor" / "uPlot.LICENSE").read_text()
    assert "MIT License" in licence and "Leon Sorokin" in licence
