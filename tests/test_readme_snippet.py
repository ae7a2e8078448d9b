"""The README: its "Testing one system" block runs and prints what the README says it prints, and
its links to its own sections resolve."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _section_block(heading: str) -> str:
    text = README.read_text()
    section = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_testing_one_system_block_prints_the_directions_it_names():
    block = _section_block("### Testing one system")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(block, "README.md", "exec"), {})
    printed = [" ".join(line.split()) for line in out.getvalue().splitlines()]
    assert printed == ["[-0.02 0. ]", "[0.02 0. ]", "[0. 0.02]"]
    prose = README.read_text().split("### Testing one system", 1)[1]
    assert "prints `[-0.02 0.]`, `[0.02 0.]`, `[0. 0.02]`" in " ".join(prose.split())


def _github_anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_within_the_readme_names_one_of_its_headings():
    text = README.read_text()
    anchors = {_github_anchor(h) for h in re.findall(r"^#{1,6} (.+)$", text, re.M)}
    links = re.findall(r"\]\(#([^)\s]+)\)", text)
    assert len(links) >= 8  # the contents line and the links in the text
    assert sorted(set(links) - anchors) == []
