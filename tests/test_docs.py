"""The documentation stays true to the code: the case-key reference is the one the
schema generates, and every relative link of the README and docs/ names a file that
exists."""

from __future__ import annotations

import re
from pathlib import Path

from fem_dem import case_reference

ROOT = Path(__file__).resolve().parents[1]


def test_the_case_reference_is_generated_from_the_schema():
    page = case_reference.PAGE
    assert page.exists(), "docs/case-reference.md is missing: run make docs"
    assert page.read_text() == case_reference.markdown(), (
        "docs/case-reference.md is stale: the case schema changed; run make docs "
        "(python3 -m fem_dem.case_reference --write) and commit the page"
    )


def test_every_relative_link_of_the_docs_exists():
    missing = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            if not (page.parent / target).exists():
                missing.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not missing, "links to files that do not exist: " + ", ".join(missing)
