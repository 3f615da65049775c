"""Every table of measured numbers in the documentation says where its numbers come from, and
they are what that source gives.

A table of numbers (a markdown table with a number outside its first column) is preceded by a
marker line:

- ``<!-- numbers: benchmarks/results/NAME.jsonl [, ...] -->``: the table reports what a
  benchmark or study wrote (its command is beside the table); every number in the table (after
  the first column) equals, to its printed digits, a number of those records (or one of them in
  per cent); a source ``jifem.paper.constants`` (a module) adds the paper's printed values (its
  ``PAPER_*`` tables);
  ``; derived: a, b`` after the records names the printed numbers that are not in them: computed
  from others of the table (a ratio, a lead) or an input of the run (a search size);
- ``<!-- numbers: rerun by tests/test_NAME.py -->``: a test reruns the command and checks the
  table to its printed digits (that test file must name the page);
- ``<!-- numbers: rendered from benchmarks/results/paper_seed0.json -->``: the tables ``jifem
  paper --seed 0`` writes (docs/studies.md), recorded in that file: every line of the table is a
  line of :func:`jifem.report.markdown.studies_markdown` of the record (the derived columns, the
  paper's AE and PE, included);
- ``<!-- numbers: inputs -->``: the numbers are inputs or definitions (defaults, a schema, a
  load table), not measurements;
- ``<!-- numbers: not rerun: WHY -->``: a measurement recorded once, before its command wrote a
  record (or by hand), that no test reruns: the open gap, said where it is.

Numbers quoted in sentences (prose: paragraphs and lists, outside tables, code blocks and
inline code) are checked on every page the same way, under a prose marker
``<!-- prose: SOURCE [, ...]; derived: a, b -->`` (SOURCE as a table's marker: records, a
module, ``inputs``, ``rerun by tests/test_NAME.py`` or ``not rerun: WHY``) whose scope runs to
the next heading or prose marker. A prose number there is one with a decimal point, an
exponent, a thousands separator or at least three digits (a size, a count of seconds or
samples, a measured value; ``n = 24`` or ``5 s`` are not parsed). Every such number of a
covered page is under a prose marker, and under a records marker it is in the records (or
derived). Timings are checked against their records, never measured in a test.
"""

import importlib
import json
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = sorted({*(p for p in (ROOT / "docs").rglob("*.md") if "api" not in p.parts),
                ROOT / "benchmarks" / "README.md", ROOT / "benchmarks" / "README_eig.md",
                ROOT / "README.md"})
#: A number (with its sign, thousands separators, decimals, exponent), also where "x" follows it
#: (a ratio, "1.6x"); not inside a word, a version or a longer number.
NUMBER = re.compile(r"(?<![\w.,])[-−]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:e[-+]?\d+)?(?!(?!x\b)\w|\.\d|,\d)")
#: Columns of targets and verdicts, not of measurements.
NOT_MEASURED = ("target", "met?")
TABLE = re.compile(r"((?:^[ \t]*\|.*\|[ \t]*\n)+)", re.MULTILINE)
MARKER = re.compile(r"^<!-- numbers: (.+?) -->\s*$")


def _numbers_of(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers_of(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _numbers_of(v)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield float(obj)


def record_numbers(path: pathlib.Path) -> np.ndarray:
    """Every number in a JSON file or in each line of a JSON-lines file."""
    text = path.read_text()
    try:
        objs = [json.loads(text)]
    except json.JSONDecodeError:
        objs = [json.loads(ln) for ln in text.splitlines() if ln.strip().startswith("{")]
    return np.unique(np.fromiter(_numbers_of(objs), float))


def source_numbers(source: str) -> np.ndarray:
    """The numbers of a record file (``benchmarks/results/...``) or of the paper's printed values
    in a module (``jifem.paper.constants``: its ``PAPER_*`` tables)."""
    if source.startswith("jifem."):
        module = importlib.import_module(source)
        objs = [v for k, v in vars(module).items() if k.startswith("PAPER_")]
        return np.unique(np.fromiter(_numbers_of(objs), float))
    path = ROOT / source
    assert path.exists(), f"{source} does not exist"
    return record_numbers(path)


def printed_equals_some(printed: str, values: np.ndarray) -> bool:
    """A value of ``values`` (or 100 x one, a per cent) rounds to ``printed``."""
    s = printed.replace("−", "-")
    mantissa, _, exponent = s.partition("e")
    digits = len(mantissa.partition(".")[2])
    if "." not in mantissa and not exponent:  # "20100": rounded to its last nonzero digit
        digits = -(len(mantissa) - len(mantissa.rstrip("0"))) if mantissa.strip("-0") else 0
    half = 0.5 * 10.0 ** (int(exponent or 0) - digits)
    want = float(s)
    tol = half * (1 + 1e-9) + 1e-12 * abs(want)
    return bool(np.any(np.abs(values - want) <= tol) or np.any(np.abs(100 * values - want) <= tol))


def _cells(row: str) -> list:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def tables():
    """(page, line, marker or None, [numbers after the first column]) of every table of numbers
    (the columns of targets and verdicts left out)."""
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in TABLE.finditer(text):
            rows = m.group(1).splitlines()
            keep = [i for i, h in enumerate(_cells(rows[0])) if i > 0 and h not in NOT_MEASURED]
            nums = [n.replace(",", "") for row in rows[2:] for i, cell in enumerate(_cells(row))
                    if i in keep for n in NUMBER.findall(cell)]
            if not nums:
                continue
            before = [ln for ln in text[:m.start()].splitlines() if ln.strip()]
            marker = MARKER.match(before[-1].strip()) if before else None
            line = text[:m.start()].count("\n") + 1
            out.append((page.relative_to(ROOT).as_posix(), line, marker and marker.group(1), nums))
    return out


PROSE = re.compile(r"^<!-- prose: (.+?) -->\s*$")
HEADING = re.compile(r"^#{1,6} ")
INLINE_CODE = re.compile(r"`[^`]*`")
#: a link target, and the attribute list after it (``{ width="420" }``)
LINK_TARGET = re.compile(r"\]\([^)]*\)(?:\{[^}]*\})?")


def _prose_number(n: str) -> bool:
    digits = n.lstrip("-−").replace(",", "")
    return "." in n or "e" in n or "," in n or len(digits.partition(".")[0]) >= 3


def prose(page: pathlib.Path):
    """(line, marker or None, [prose numbers]) of each scope of a page: the text before its
    first prose marker, then each prose marker's scope, cut at every heading; tables (lines
    starting with ``|``), fenced and indented code, HTML comments, inline code and link targets
    left out."""
    out, marker, nums, start, fenced, code, blank = [], None, [], 1, False, False, True
    for i, ln in enumerate(page.read_text().splitlines(), 1):
        s = ln.strip()
        # indented code: a line of 4+ spaces after a blank line (or more code); within a list
        # item a lazy continuation line of 4+ spaces is prose
        code = bool(s) and ln.startswith("    ") and (blank or code) or (code and not s)
        blank = not s
        m = PROSE.match(s)
        if not fenced and (m or HEADING.match(ln)):
            if nums:
                out.append((start, marker, nums))
            marker, nums, start = (m.group(1) if m else None), [], i
            continue
        if s.startswith("```"):
            fenced = not fenced
            continue
        if fenced or code or s.startswith(("|", "<!--")):
            continue
        text = LINK_TARGET.sub("]", INLINE_CODE.sub("", ln))
        nums += [n.replace(",", "") for n in NUMBER.findall(text) if _prose_number(n)]
    if nums:
        out.append((start, marker, nums))
    return out


def _check_marker(marker: str) -> bool:
    return marker == "inputs" or marker.startswith(("benchmarks/results/", "jifem.",
                                                    "rendered from ")) or (
        marker.startswith("not rerun: ") and len(marker) > 20) or marker.startswith("rerun by ")


def test_prose_numbers_are_under_a_marker_and_in_their_records():
    bare, wrong = [], []
    covered = [(page.relative_to(ROOT).as_posix(), prose(page)) for page in PAGES]
    for name, scopes in covered:
        page = ROOT / name
        for line, marker, nums in scopes:
            if marker is None:
                bare.append(f"{name}:{line}: {nums[:6]}")
                continue
            assert _check_marker(marker), (name, line, marker)
            if marker.startswith("rerun by "):
                test = ROOT / marker.removeprefix("rerun by ").strip()
                assert test.exists() and page.name in test.read_text(), (name, line, marker)
            if not marker.startswith(("benchmarks/results/", "jifem.")):
                continue
            files, _, derived = marker.partition("; derived: ")
            values = np.concatenate([source_numbers(s.strip()) for s in files.split(",")])
            keep = {d.strip().replace(",", "") for d in derived.split(",")}
            absent = [n for n in nums if not printed_equals_some(n, values) and n not in keep]
            if absent:
                wrong.append(f"{name}:{line}: {absent[:8]}")
    assert not bare, f"prose numbers without a <!-- prose: ... --> line above them: {bare}"
    assert not wrong, f"prose numbers not in the records their marker names: {wrong}"


def test_every_record_a_marker_names_is_named_on_its_page():
    """A reader finds the command of each record: the page names the record (or its folder)
    outside the markers, beside the command that writes it."""
    missing = []
    for page in PAGES:
        text = page.read_text()
        body = re.sub(r"<!--.*?-->", "", text, flags=re.S)
        for m in re.finditer(r"<!-- (?:numbers|prose): (.+?) -->", text):
            for src in m.group(1).partition("; derived: ")[0].split(","):
                src = src.strip()
                if not src.startswith("benchmarks/results/"):
                    continue
                folder, _, name = src.removeprefix("benchmarks/results/").rpartition("/")
                if name.rsplit(".", 1)[0] not in body and not (folder and f"{folder}/" in body):
                    missing.append(f"{page.relative_to(ROOT).as_posix()}: {src}")
    assert not missing, f"records named only in markers: {sorted(set(missing))}"


def test_every_table_of_numbers_says_where_they_come_from():
    bare = [f"{page}:{line}" for page, line, marker, _ in tables() if marker is None]
    assert not bare, f"tables of numbers without a <!-- numbers: ... --> line: {bare}"


def test_recorded_numbers_are_in_their_records():
    wrong = []
    for page, line, marker, nums in tables():
        if not marker or not marker.startswith(("benchmarks/results/", "jifem.")):
            continue
        files, _, derived = marker.partition("; derived: ")
        values = np.concatenate([source_numbers(s.strip()) for s in files.split(",")])
        absent = [n for n in nums if not printed_equals_some(n, values)
                  and n not in {d.strip() for d in derived.split(",")}]
        if absent:
            wrong.append(f"{page}:{line}: {absent[:8]}")
    assert not wrong, f"numbers not in the records the table names: {wrong}"


def test_rendered_tables_are_the_rendering_of_their_record():
    from jifem.report.markdown import studies_markdown

    rendered = {}
    for page, line, marker, _ in tables():
        if not marker or not marker.startswith("rendered from "):
            continue
        source = marker.removeprefix("rendered from ").strip()
        if source not in rendered:
            record = json.loads((ROOT / source).read_text())
            rendered[source] = set(studies_markdown(record).splitlines())
        text = (ROOT / page).read_text()
        table = TABLE.match(text, text.index("\n|", len("\n".join(text.splitlines()[:line - 2]))) + 1)
        lines = table.group(1).splitlines()
        assert lines[0].startswith("|") and not set(lines) - rendered[source], (
            f"{page}:{line}: rows that {source} does not render: {sorted(set(lines) - rendered[source])[:3]}")


def test_rerun_tables_name_a_test_that_reads_the_page():
    for page, line, marker, _ in tables():
        if marker and marker.startswith("rerun by "):
            test = ROOT / marker.removeprefix("rerun by ").strip()
            assert test.exists(), f"{page}:{line}: {test} does not exist"
            assert pathlib.Path(page).name in test.read_text(), f"{test} does not read {page}"
        elif marker:
            assert marker == "inputs" or marker.startswith(("benchmarks/results/", "jifem.",
                                                            "rendered from ")) or (
                marker.startswith("not rerun: ") and len(marker) > 20), (page, line, marker)


@pytest.mark.parametrize("printed, values, ok", [
    ("1.23", [1.2349], True), ("1.23", [1.236], False), ("95.7", [0.957], True),
    ("−3.04", [-3.0416], True), ("2.5e+03", [2480.0], True), ("2.5e+03", [2600.0], False)])
def test_the_rounding_rule(printed, values, ok):
    assert printed_equals_some(printed, np.array(values)) is ok
