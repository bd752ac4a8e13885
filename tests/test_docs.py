"""Generated documentation is fresh: the FMU interface table in docs/fmu.md is what the interface table
(fmu/stewart_platform_interface.py) prints, so a variable added there without regenerating fails here."""

from pathlib import Path

from fmu.interface import markdown_table

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_fmu_doc_interface_table_is_generated_from_the_interface():
    text = (DOCS / "fmu.md").read_text()
    start = text.index("| name | causality |")
    end = text.find("\n\n", start)
    table = text[start:] if end < 0 else text[start:end + 1]
    assert table == markdown_table(collapse=True), (
        "docs/fmu.md's interface table is stale: regenerate it with "
        "`python -m fmu.interface --markdown --collapse`")


def test_readme_links_point_to_existing_files():
    readme = (DOCS.parent / "README.md").read_text()
    import re
    for target in re.findall(r"\]\(((?:docs|examples)/[^)#]+)\)", readme):
        assert (DOCS.parent / target).exists(), target
