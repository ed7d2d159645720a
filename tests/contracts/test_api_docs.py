"""The API reference (``docs/api/*.md``, built by mkdocstrings in ``mkdocs build --strict``) has a
section for every public module of the six packages, and every page is in ``mkdocs.yml``'s nav.
The build itself runs in ``.ci/run`` (mkdocs is the ``docs`` extra, not a test dependency)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("sfm", "runs", "envs", "agents", "training", "studies")


def public_modules(package: str) -> list[str]:
    """The public modules and subpackages under ``evacgym.<package>`` (at any depth), not the package."""
    out = []
    for p in (ROOT / "evacgym" / package).rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if len(parts) > 2 and not any(x.startswith("_") for x in parts):
            out.append(".".join(parts))
    return sorted(out)


def documented(text: str) -> set[str]:
    """The objects of the ``::: NAME`` directives of a page's text."""
    return set(re.findall(r"^::: (evacgym[\w.]*)\s*$", text, re.M))


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_module_has_a_section(package: str) -> None:
    page = ROOT / "docs" / "api" / f"{package}.md"
    got = documented(page.read_text(encoding="utf-8"))
    missing = [m for m in public_modules(package) if m not in got]
    assert not missing, f"{page.relative_to(ROOT)} has no '::: MODULE' section for {missing}"
    stale = [m for m in got - {f"evacgym.{package}"} if m not in public_modules(package)]
    assert not stale, f"{page.relative_to(ROOT)} documents modules that do not exist: {stale}"


def test_every_api_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for page in sorted((ROOT / "docs" / "api").glob("*.md")):
        assert f"api/{page.name}" in nav, f"mkdocs.yml's nav does not list docs/api/{page.name}"


def test_documented_reads_the_directives() -> None:
    text = "# x\n\n::: evacgym.sfm\n    options:\n      members: false\n\n::: evacgym.sfm.forces\n"
    assert documented(text) == {"evacgym.sfm", "evacgym.sfm.forces"}
