"""The README and the docs pages keep their promises: size, set-up commands, links, tables, no history.

* README.md stays a product page: at most 12 KiB.
* Its quick start's two set-up commands are exactly the documented ones; the
  checks-and-tests one is the last line of ``.ci/run`` (what CI runs), and
  both start by making the virtual environment (a PEP 668 Python refuses
  ``pip install`` outside one).  The main command writes the report the
  quick start tells the reader to open.
* The scenarios table of the README lists every shipped config and sweep.
* Every relative link of README.md and docs/*.md names a file in the
  repository, and its ``#anchor`` a heading of that file; a section cited by
  name (a page, a comma, the heading in double quotes) is a heading there.  No page cites a path
  outside the repository.
* No table row of README.md or docs/*.md has a code span with an unescaped
  ``|``: GitHub's table parser splits the cell there, inside the code span;
  every row has as many cells as its header.
* What a user reads describes the product as it is: README.md, docs/*.md, the
  configs, and the docstrings and comments of the package, the CLI, the
  benchmarks, the examples and the tests carry no development history (issue
  numbers, work sessions, commit hashes told as history, a value's past next
  to its present, review rounds, dates of work).  Each pattern of the table
  is shown to find a planted line and to pass product text.
"""

from __future__ import annotations

import ast
import io
import os
import re
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]

MAIN_COMMAND = (
    "python3 -m venv .venv && .venv/bin/python -m pip install -c requirements-lock.txt -e . "
    "&& .venv/bin/mpc-push compare configs/paper_nominal.yaml --out results-local"
)
#: what the quick start tells the reader to open after the main command
REPORT = "results-local/paper_nominal/report.html"
CHECKS_COMMAND = (
    "python3 -m venv .venv && . .venv/bin/activate && python -m pip install -c requirements-lock.txt "
    '-e ".[test,mujoco,docs]" && ruff check && ruff format --check && mypy && lint-imports --no-cache '
    "&& python -m pytest -q -n 2"
)
VENV = "python3 -m venv .venv && "

#: Development history in user-facing text: (name, pattern), matched case-insensitively on each
#: line joined to the next one (a phrase may wrap), reported at the line it starts on.
HISTORY = [
    ("issue number", r"\bissues? ?(?:#|no\.? ?)?\d+|\bissue #"),
    ("the issue", r"\bthe issue(?:'s)?\b"),
    ("bare issue or pull-request reference", r"(?<![\w'\"&/=#])#\d+\b(?!['\"\w])"),
    ("a work session", r"\b(?:this|that|previous|earlier|last|next|other|two|an earlier) sessions?\b"),
    ("before a change", r"\bbefore (?:this|the|that) (?:change|session|work|commit|round|fix|rewrite)\b"),
    ("a commit as history", r"(?<!baseline )\bcommit [0-9a-f]{7,40}\b"),
    ("a commit as history", r"\b(?:since|until|after|before|from|at|in) [0-9a-f]{7,40}\b"),
    ("was X, now Y", r"\bwas [-+]?\d[\d.]*\b[^\n]*\bnow\b"),
    ("was X, now Y", r"\bwas\b[^.;\n]{0,80}, now\b"),
    ("was X, now Y", r"\(was [-+]?\d"),
    ("was X, now Y", r"\bused to be\b|\b(?:it|this|that|which) used to\b|\bpreviously\b|\bformerly\b"),
    ("was X, now Y", r"\bno longer (?:needed|used|supported|necessary|required|exists?|the case|does|has)\b"),
    ("was X, now Y", r"\btoday's\b|\bthe old (?:code|version|behaviou?r|race|path|layout)\b|\bretired\b"),
    ("what was tried", r"\btried, did not\b|\bdid not pay\b|\bwas tried\b"),
    ("a round of work", r"\bthis round\b|\bof this round\b|\bround \d+\b"),
    ("a review as history", r"\baudit(?:ed)? (?:found|showed)\b|\bthe audit\b|\breview (?:found|showed)\b"),
    ("a review as history", r"\bred[- ]?team"),
    ("a plan as history", r"\b(?:integration|implementation) plan\b|\bas planned\b"),
    ("a date of work", r"\b20\d\d-[01]\d-[0-3]\d\b"),
]
HISTORY_RE = [(name, re.compile(pattern, re.IGNORECASE)) for name, pattern in HISTORY]


def history_markers(text: str) -> list[str]:
    """Each history marker in ``text``: ``'line N: name: "match"'``, one per line and name.

    A line is matched between its neighbours (a phrase may wrap, a look-behind
    may need the line before); a match counts at the line it starts on.
    """
    found = []
    lines = text.splitlines()
    for n, line in enumerate(lines, 1):
        before = lines[n - 2].strip() + " " if n > 1 else ""
        after = " " + lines[n].strip() if n < len(lines) else ""
        joined = before + line + after
        start, end = len(before), len(before) + len(line)
        for name, rx in HISTORY_RE:
            m = next((m for m in rx.finditer(joined) if start <= m.start() < end), None)
            entry = f'line {n}: {name}: "{m.group(0)}"' if m else None
            if entry and not any(f.startswith(f"line {n}: {name}:") for f in found):
                found.append(entry)
    return found


def python_prose(source: str) -> str:
    """The docstrings and comments of a Python source, each on the line it starts at, the rest blank."""
    lines = [""] * (source.count("\n") + 2)

    def put(lineno: int, text: str) -> None:
        for i, part in enumerate(text.splitlines()):
            if lineno - 1 + i < len(lines):
                lines[lineno - 1 + i] += " " + part

    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            put(tok.start[0], tok.string.lstrip("#:! "))  # the text, so a wrapped comment reads on
    # docstrings: of modules, classes and functions, and the bare strings documenting attributes
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            if isinstance(node.value.value, str):
                put(node.lineno, node.value.value)
    return "\n".join(lines)


def _user_files() -> list[Path]:
    files = [*PAGES, *sorted((ROOT / "configs").rglob("*.yaml"))]
    for folder in ("mpc_push", "cli", "benchmarks", "examples", "tests"):
        files += sorted(p for p in (ROOT / folder).rglob("*.py") if ".venv" not in p.parts)
    return files


def _prose(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    return python_prose(text) if path.suffix == ".py" else text


def _quick_start() -> str:
    text = README.read_text(encoding="utf-8")
    return text.split("\n## Quick start\n", 1)[1].split("\n## ", 1)[0]


def _quick_start_blocks() -> list[str]:
    return re.findall(r"^```bash\n(.*?)\n```$", _quick_start(), re.MULTILINE | re.DOTALL)


def _blank_code_blocks(text: str) -> str:
    """``text`` with each fenced code block's lines blanked (line numbers kept)."""

    def blank(block: re.Match[str]) -> str:
        return "\n" * block.group(0).count("\n")

    return re.sub(r"^```.*?^```", blank, text, flags=re.MULTILINE | re.DOTALL)


def test_readme_is_a_product_page_of_at_most_12_kib() -> None:
    size = len(README.read_bytes())
    assert size <= 12 * 1024, f"README.md is {size} bytes; move detail into docs/"


def test_quick_start_has_exactly_the_two_set_up_commands() -> None:
    assert _quick_start_blocks() == [MAIN_COMMAND, CHECKS_COMMAND]


def test_checks_command_is_what_ci_runs() -> None:
    lines = [line for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines() if line.strip()]
    assert lines[-1] == CHECKS_COMMAND == _quick_start_blocks()[1]


@pytest.mark.parametrize("command", [MAIN_COMMAND, CHECKS_COMMAND], ids=["main", "checks"])
def test_each_set_up_command_starts_by_making_the_venv(command: str) -> None:
    assert command.startswith(VENV)
    rest = command[len(VENV) :]
    # after the venv, pip and the tools are the venv's, never a system pip (PEP 668)
    pip = (".venv/bin/python -m pip install", ". .venv/bin/activate && python -m pip install")
    assert rest.startswith(pip)
    assert "sudo" not in command and "--break-system-packages" not in command


def test_install_page_gives_the_same_two_commands() -> None:
    text = (ROOT / "docs" / "install.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```bash\n(.*?)\n```$", text, re.MULTILINE | re.DOTALL)
    assert blocks[:2] == [MAIN_COMMAND, CHECKS_COMMAND]


def test_quick_start_names_the_report_and_the_newest_releases_check() -> None:
    text = " ".join(_quick_start().split())
    assert f"`{REPORT}`" in text
    for words in ("`.ci/newest`", "`.ci/lock`", "`requirements-lock.txt`", "moved a number or broke an API"):
        assert words in text, words


@pytest.mark.slow
def test_the_main_command_writes_the_report_the_quick_start_opens(tmp_path: Path) -> None:
    """The main command's last step, on this checkout's code: the report lands where the README says."""
    step = MAIN_COMMAND.rsplit(" && ", 1)[1]
    assert step.startswith(".venv/bin/mpc-push ")
    args = step.split()[1:]
    # this checkout's package and CLI first on the path, whatever is installed
    code = tmp_path / "code"
    code.mkdir()
    (code / "mpc_push").symlink_to(ROOT / "mpc_push")
    (code / "mpc_push_cli").symlink_to(ROOT / "cli")
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    res = subprocess.run(
        [sys.executable, "-m", "mpc_push_cli.main", *args],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(code)},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    report = tmp_path / REPORT
    assert report.is_file()
    html = report.read_text(encoding="utf-8")
    assert "<img" in html and 'src="data:image/' in html  # self-contained: the figures inline
    for controller in ("paper-desired", "paper-actual", "mpc"):
        assert (report.parent / controller / "trajectory.csv").is_file()


def test_the_scenarios_table_lists_every_shipped_file() -> None:
    section = README.read_text(encoding="utf-8").split("\n## Scenarios", 1)[1].split("\n## ", 1)[0]
    first_cells = [row.split("|")[1] for row in section.splitlines() if row.startswith("| `")]
    listed = set(re.findall(r"`([\w/]+\.yaml)`", " ".join(first_cells)))
    shipped = {p.relative_to(ROOT / "configs").as_posix() for p in (ROOT / "configs").rglob("*.yaml")}
    assert listed == shipped


def test_the_license_is_the_mit_text_pyproject_names() -> None:
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(r'^license = "MIT"$', pyproject, re.MULTILINE)
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License\n\nCopyright (c) 2026 mpc-push contributors\n")
    assert 'THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND' in text


def test_the_changelog_keeps_a_changelog() -> None:
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert text.startswith("# Changelog\n")
    versions = re.findall(r"^## \[([^\]]+)\]", text, re.MULTILINE)
    assert versions and versions[0] == "Unreleased"
    kinds = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
    for block in re.split(r"^## ", text, flags=re.MULTILINE)[1:]:
        headings = re.findall(r"^### (.+)$", block, re.MULTILINE)
        assert headings and set(headings) <= kinds, headings


LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def relative_links(text: str) -> list[str]:
    """Targets of the inline Markdown links of ``text`` that are not URLs or mail (``#anchor`` kept)."""
    text = _blank_code_blocks(text)  # no links in code blocks
    text = re.sub(r"`[^`\n]*`", "", text)
    return [t for t in LINK.findall(text) if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.IGNORECASE)]


def heading_anchors(text: str) -> set[str]:
    """The anchors GitHub gives the headings of a Markdown page (its slugger, duplicates numbered)."""
    anchors: set[str] = set()
    for line in _blank_code_blocks(text).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        title = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", m.group(1))  # a link's text
        slug = re.sub(r"[^\w\- ]", "", title.replace("`", "").lower()).replace(" ", "-")
        anchor, k = slug, 0
        while anchor in anchors:
            k += 1
            anchor = f"{slug}-{k}"
        anchors.add(anchor)
    return anchors


def test_heading_anchors_follow_github() -> None:
    page = "# T\n\n## Regenerating `results/`\n## Measured (4 s, rigid plant)\n## A\n## A\n"
    page += "```\n# not a heading\n```\n"
    assert heading_anchors(page) == {"t", "regenerating-results", "measured-4-s-rigid-plant", "a", "a-1"}


def broken_links(page: Path, root: Path = ROOT) -> list[str]:
    """The relative links of ``page`` whose file is missing, outside ``root``, or lacks the anchor."""
    broken = []
    for target in relative_links(page.read_text(encoding="utf-8")):
        name, _, anchor = target.partition("#")
        path = (page.parent / name).resolve() if name else page
        if not path.exists() or (path != root and root not in path.parents):
            broken.append(target)
        elif anchor and (path.suffix != ".md" or anchor not in heading_anchors(path.read_text("utf-8"))):
            broken.append(target)
    return broken


@pytest.mark.parametrize("page", [*PAGES, ROOT / "CHANGELOG.md"], ids=lambda p: p.name)
def test_every_relative_link_names_a_file_in_the_repository(page: Path) -> None:
    broken = broken_links(page)
    assert not broken, f"{page.relative_to(ROOT)}: links to missing files or headings: {broken}"


def test_the_link_check_finds_a_missing_file_and_a_missing_heading(tmp_path: Path) -> None:
    (tmp_path / "other.md").write_text("# Other\n\n## Newest releases\n", encoding="utf-8")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n[a](other.md#newest-releases) [b](other.md#oldest) [c](gone.md) [d](#page) [e](#nope)\n"
        "`[f](gone.md)` [g](https://example.org/x)\n",
        encoding="utf-8",
    )
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "in.md").write_text("[up](../other.md#other) [out](../../x.md)\n", encoding="utf-8")
    assert broken_links(page, tmp_path) == ["other.md#oldest", "gone.md", "#nope"]
    assert broken_links(tmp_path / "sub" / "in.md", tmp_path) == ["../../x.md"]


#: a page, then its section's title in double quotes: a section cited by its title
SECTION = re.compile(r"\b((?:docs/)?[\w-]+\.md|README)\)?,? \"([^\"]+)\"")


def section_citations(path: Path) -> list[tuple[str, str]]:
    """(page, title) of each section ``path`` cites by name, the title's wrapped lines joined."""
    text = _prose(path)
    if path.suffix != ".md":
        text = re.sub(r"\n\s*#\s*", " ", text)  # a comment's lines
    return SECTION.findall(" ".join(text.split()))


def _citing_files() -> list[Path]:
    return [p for p in _user_files() if section_citations(p)] + [ROOT / ".ci" / "newest"]


def missing_sections(path: Path) -> list[str]:
    """The sections ``path`` cites by name that are no heading of the page it names."""
    missing = []
    for page, title in section_citations(path):
        target = ROOT / "README.md" if page in ("README", "README.md") else ROOT / "docs" / Path(page).name
        text = _blank_code_blocks(target.read_text(encoding="utf-8")) if target.is_file() else ""
        headings = re.finditer(r"^#{1,6}\s+(.*?)\s*$", text, re.MULTILINE)
        titles = {" ".join(m.group(1).replace("`", "").split()) for m in headings}
        if title.replace("`", "") not in titles:
            missing.append(f'{page}, "{title}"')
    return missing


@pytest.mark.parametrize("path", _citing_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_a_section_cited_by_name_is_a_heading_of_that_page(path: Path) -> None:
    assert section_citations(path)
    missing = missing_sections(path)
    assert not missing, f"{path.relative_to(ROOT)} cites no such heading: {missing}"


def test_the_section_check_finds_a_missing_heading(tmp_path: Path) -> None:
    conf = tmp_path / "c.yaml"
    conf.write_text('# see docs/install.md, "Newest\n# releases" and docs/install.md, "Oldest releases"\n')
    page = tmp_path / "p.md"
    page.write_text('[install.md](install.md), "Test tiers"; [gone.md](gone.md), "Newest releases"\n')
    readme = tmp_path / "r.py"
    readme.write_text('"""As the README says (README, "Quick start"; README, "Model error")."""\n')
    assert missing_sections(conf) == ['docs/install.md, "Oldest releases"']
    assert missing_sections(page) == ['gone.md, "Newest releases"']
    assert missing_sections(readme) == ['README, "Model error"']


#: a path that leaves the repository: up from its root, or a home or machine folder
OUTSIDE = re.compile(r"(?:^|[\s`(\"'=])(~/\S+|/(?:home|work|root|Users|mnt|srv)/\S+|(?:\.\./)+[\w.-]\S*)")


def paths_outside(page: Path, root: Path = ROOT) -> list[str]:
    """Paths ``page`` cites that are outside ``root`` (``../`` counted from the page's folder)."""
    out = []
    for m in OUTSIDE.finditer(page.read_text(encoding="utf-8")):
        cited = m.group(1).rstrip(".,;:)`\"'")
        ups = re.match(r"(?:\.\./)*", cited)
        depth = len(page.parent.relative_to(root).parts)
        if cited.startswith("../") and ups and depth >= len(ups.group(0)) // 3:
            continue
        out.append(cited)
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_page_cites_a_path_outside_the_repository(page: Path) -> None:
    assert not paths_outside(page), page.relative_to(ROOT)


def test_the_outside_check_finds_a_shared_folder(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    text = "see ../shared/notes.md, `../../x` and /work/main/a.py, ~/x; inside: ../configs/a.yaml, /tmp/b\n"
    top, page = tmp_path / "README.md", tmp_path / "docs" / "page.md"
    top.write_text(text, encoding="utf-8")
    page.write_text(text, encoding="utf-8")
    outside = ["../../x", "/work/main/a.py", "~/x"]
    assert paths_outside(top, tmp_path) == ["../shared/notes.md", *outside, "../configs/a.yaml"]
    assert paths_outside(page, tmp_path) == outside


def split_code_spans(line: str) -> list[tuple[bool, str]]:
    """``line`` as (inside a code span, text) pieces, by CommonMark's backtick-run rule."""
    pieces: list[tuple[bool, str]] = []
    i, start = 0, 0
    while i < len(line):
        if line[i] == "`" and (i == 0 or line[i - 1] != "\\"):
            j = i
            while j < len(line) and line[j] == "`":
                j += 1
            run = line[i:j]
            close = re.search(rf"(?<!`){re.escape(run)}(?!`)", line[j:])
            if close is None:
                i = j
                continue
            pieces.append((False, line[start:i]))
            pieces.append((True, line[j : j + close.start()]))
            i = start = j + close.end()
        else:
            i += 1
    pieces.append((False, line[start:]))
    return pieces


def table_cell_breaks(text: str) -> list[str]:
    """Table rows of ``text`` with a code span holding an unescaped ``|``, or unlike the header in cells."""
    bad = []
    cells = None
    for n, line in enumerate(_blank_code_blocks(text).splitlines(), 1):
        row = line.strip()
        if not row.startswith("|"):
            cells = None
            continue
        for inside, piece in split_code_spans(row):
            if inside and re.search(r"(?<!\\)\|", piece):
                bad.append(f"line {n}: `{piece}`")
        # GitHub splits a row at every unescaped pipe, inside code spans too
        parts = re.split(r"(?<!\\)\|", row)[1:]  # the row starts with a pipe
        count = len(parts) - (parts[-1].strip() == "")  # and may end with one
        if cells is None:
            cells = count  # the header
        elif count != cells:
            bad.append(f"line {n}: {count} cells, the header has {cells}")
    return bad


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_table_cell_is_split_inside_a_code_span(page: Path) -> None:
    bad = table_cell_breaks(page.read_text(encoding="utf-8"))
    assert not bad, f"{page.relative_to(ROOT)}: {bad}"


def test_the_table_check_finds_a_split_cell() -> None:
    assert table_cell_breaks("| a | b |\n|---|---|\n| x | `|tau_i| <= 19 N` |\n") == [
        "line 3: `|tau_i| <= 19 N`",
        "line 3: 4 cells, the header has 2",
    ]
    assert table_cell_breaks("| a | b |\n|---|---|\n| x | |e_x| |\n") == ["line 3: 4 cells, the header has 2"]
    assert table_cell_breaks("| a |\n|---|\n| `x \\| y` |\n| ``a`b`` |\n") == []
    assert table_cell_breaks("text `a | b` outside a table\n") == []
    assert table_cell_breaks("```\n| a | b |\n| c |\n```\n| a |\n|---|\n| `a\\|b` |\n") == []


@pytest.mark.parametrize("path", _user_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_development_history_in_what_a_user_reads(path: Path) -> None:
    found = history_markers(_prose(path))
    assert not found, f"{path.relative_to(ROOT)}: " + "; ".join(found)


#: one line per pattern of HISTORY, each of which only that line's pattern family must find
PLANTED = [
    "The step takes 4 us (issue 15).",
    "Issue #7 is open.",
    "The cases are the issue's.",
    "Fixed in #12.",
    "Measured before this session on the same machine.",
    "with other sessions' jobs running",
    "3.48 s at commit f78b5a2.",
    "the same numbers since 3cd1346",
    "The paper step was 6.0 us, now 3.7 us.",
    "The loop was slower, now it is not.",
    "over 400 steps (was 800, 4.5 s)",
    "the writer used to be slow",
    "previously a list",
    "a flag that is no longer needed",
    "the pattern is today's",
    "the file is retired into this one",
    "Tried, did not pay: a faster writer.",
    "a shift was tried and",
    "as before the change, the loop",
    "found in round 2",
    "the audit found two defects",
    "a red-team pass",
    "an independent review found",
    "## Integration plan (as planned)",
    "measured on 2026-12-15",
    "measured before the\nchange",
]
CLEAN = [
    "the baseline commit c1167dd, the reference",
    "the baseline\ncommit c1167dd",
    "--set \"description='run #3'\"",
    "once per test session",
    "the OSQP session around it",
    "the estimate predicted to now",
    "color #1f77b4",
    "its in-contact model no longer holds",
    "where the mode is no longer valid",
    "the matrix used to compute the gain",
    "the commands issued since",
    "round-off zeros removed",
    "the previous plan, shifted",
    "the old one's place in one rename",
    "a folder of an older layout",
]


def test_every_pattern_has_a_planted_line() -> None:
    found = {name for line in PLANTED for f in history_markers(line) for name in [f.split(": ")[1]]}
    assert found == {name for name, _ in HISTORY}


@pytest.mark.parametrize("line", PLANTED)
def test_the_history_check_finds_a_planted_line(line: str, tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(f"# Page\n\nText.\n{line}\n", encoding="utf-8")
    source = tmp_path / "mod.py"
    comment = line.replace("\n", "\n# ")
    source.write_text(f'"""Module."""\n\nX = 1  # {comment}\n\n\ndef f():\n    """{line}"""\n', "utf-8")
    assert {f.split(":")[0] for f in history_markers(_prose(page))} == {"line 4"}
    docstring = 7 + line.count("\n")  # below the comment's lines
    assert {f.split(":")[0] for f in history_markers(_prose(source))} == {"line 3", f"line {docstring}"}


@pytest.mark.parametrize("line", CLEAN)
def test_the_history_check_passes_product_text(line: str) -> None:
    assert history_markers(line) == []


def test_code_strings_are_not_prose() -> None:
    source = 'LABEL = "before issue 15"\n\n\ndef f():\n    return "issue 3"\n'
    assert history_markers(python_prose(source)) == []
