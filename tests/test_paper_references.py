"""Every citation of the paper uses the paper's own numbering (issue 30).

``tests/data/paper_items.json`` (written once by ``bench/paper_items.py`` from the paper's
LaTeX) lists the paper's sections, appendices, tables, figures and numbered equations with
the numbers LaTeX gives them: main text 1, 2, ...; inside appendix X: X1, X2, ... (every
numbered line of an ``align`` counts). This test scans the project's prose -- code
comments, docstrings and strings under ``wingopt/`` (its stage and preset definitions
included), ``docs/``, ``README.md`` and ``lockfiles/README.md`` -- for citations and checks

1. that each resolves to an existing item of the right kind, and
2. for the items an audit found cited with other numbers, that no citation with the old
   number sits next to the item's subject (e.g. no "Table 3" beside the partitions), and
   that a grep for the old labels (``FORBIDDEN``) finds none.

Old labels kept on purpose (a hashed stage description) are listed in ``KEPT``.

What counts as a citation of the paper (``references`` below):

* a kind word and a number list: ``Table``/``Tables``/``Tab.``, ``Eq.``/``Eqs.``/
  ``Equation(s)``, ``Fig.``/``Figs.``/``Figure(s)``, ``App.``/``Appendix``/``Appendices``,
  ``§``; the list runs on through ``-``, ``–``, ``,``, ``/``, ``and``, ``or`` (``Eq. D1–D5,
  D7``, ``Tables 9-12``, ``§3.8–3.9``, ``Eq. A2 and A5``); a range is checked at both ends;
* ``Eq.``, ``Fig.`` and ``App.`` citations, and any table or section number carrying an
  appendix letter (``Table F1``, ``§A.1``), are always the paper's: the project numbers no
  equations, figures or appendices of its own;
* ``Table N`` is the paper's unless the nearest source word before it in the same sentence
  is ``SPEC`` (the project's tables are not numbered);
* ``§N`` is the paper's when the nearest source word before it in the same sentence is
  ``paper``/``paper's`` (not ``SPEC``), or when the same parenthesis cites an equation,
  figure or appendix of the paper; any other ``§`` (``SPEC §8``, a document's own
  sections, ``Hydrodynamics, §373``) is not a citation of the paper.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ITEMS = json.loads((ROOT / "tests" / "data" / "paper_items.json").read_text(encoding="utf-8"))["items"]

#: The files scanned: the package (code, stage and preset definitions, report templates),
#: the documentation and the two READMEs.
SCANNED_SUFFIXES = {".py", ".md", ".toml", ".txt", ".html", ".css", ".js", ".json", ".cfg", ".ini"}


#: Old labels kept on purpose, each with its reason: (file, the exact text of its line).
#: A stage's ``description`` enters the stage's definition hash, so rewording it would make
#: every locked study's stage stale; the split stage keeps the label it was locked with
#: (the comment above it in ``stages.toml`` gives the paper's number).
KEPT = [
    ("wingopt/stagedefs/stages.toml",
     'description = "Six partitions (paper Table 3) and six structured-OOD categories; sealed test labels"'),
]


def kept(path: Path, line_text: str) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return any(rel == f and line_text.strip() == t for f, t in KEPT)


def scanned_files() -> list[Path]:
    files = [p for p in (ROOT / "wingopt").rglob("*") if p.is_file() and p.suffix in SCANNED_SUFFIXES]
    files += sorted((ROOT / "docs").glob("*.md"))
    files += [ROOT / "README.md", ROOT / "lockfiles" / "README.md"]
    return sorted(p for p in files if p.exists() and "__pycache__" not in p.parts)


# --- the paper's items -------------------------------------------------------------------

KIND_OF = {"table": "table", "equation": "equation", "figure": "figure", "appendix": "appendix", "section": "section"}
NUMBERS: dict[str, set[str]] = {k: set() for k in KIND_OF}
for _it in ITEMS:
    NUMBERS[_it["kind"]].add(_it["number"])
NUMBERS["section"] |= NUMBERS["appendix"]  # §A, §G.2


def test_items_table_is_the_papers_numbering():
    """Spot checks of ``paper_items.json`` against the seed's environments and labels."""
    by_label = {it["label"]: (it["kind"], it["number"]) for it in ITEMS if it["label"]}
    assert by_label["tab:frozen_splits"] == ("table", "4")
    assert by_label["tab:external_target_metrics_appendix"] == ("table", "F1")
    assert by_label["tab:optimization_sensitivity_appendix"] == ("table", "G3")
    assert by_label["eq:directional_objective"] == ("equation", "E9")
    assert by_label["eq:model_selection_score_main"] == ("equation", "12")
    assert by_label["eq:sigma_floor_appendix"] == ("equation", "D7")
    assert by_label["eq:ensemble_estimators_appendix"] == ("equation", "B8")
    assert by_label["eq:external_metrics"] == ("equation", "F3")
    assert by_label["fig:ood_map"] == ("figure", "6")
    assert by_label["fig:directional_sign_coexistence"] == ("figure", "18")
    assert by_label["fig:external_realized_pareto"] == ("figure", "26")
    assert by_label["sec:data_partitioning"] == ("section", "3.5")
    assert by_label["sec:conformal_method"] == ("section", "3.8")
    assert by_label["sec:support_method"] == ("section", "3.9")
    assert by_label["sec:robust_optimization"] == ("section", "3.10")
    assert by_label["app:sensitivity"] == ("appendix", "G")
    assert len(NUMBERS["table"]) == 19 and len(NUMBERS["figure"]) == 26
    assert sorted(NUMBERS["appendix"]) == list("ABCDEFG")


# --- finding the citations ---------------------------------------------------------------

KIND_WORDS = {
    "table": r"Tables?|Tab\.",
    "equation": r"Eqs?\.|Equations?",
    "figure": r"Figs?\.|Figures?",
    "appendix": r"App\.|Appendix|Appendices",
    "section": r"§§?",
}
NUM = {
    "table": r"[A-G]?\d{1,2}(?![A-Za-z])",
    "equation": r"[A-G]?\d{1,2}(?![A-Za-z])",
    "figure": r"[A-G]?\d{1,2}(?![A-Za-z])",
    "appendix": r"[A-G](?![A-Za-z])",
    "section": r"(?:\d{1,3}|[A-G](?![A-Za-z]))(?:\.\d{1,2}){0,2}(?:[a-z](?![A-Za-z]))?",
}
SEP = r"\s*(?:-|–|—|,|/|\band\b|\bor\b)\s*"
RANGE_SEP = ("-", "–", "—")
ABBREVIATIONS = ("Eq.", "Eqs.", "Fig.", "Figs.", "App.", "Tab.", "e.g.", "i.e.", "cf.", "vs.", "Sec.")


def _cite_re(kind: str) -> re.Pattern:
    num = NUM[kind]
    # a number inside the list may repeat the kind word: "Table 2 / Table A1"
    item = rf"(?:(?:{KIND_WORDS[kind]})[ ~\u00a0]*)?{num}(?![\d.]\d|,\d{{3}})"
    return re.compile(
        rf"(?<![A-Za-z])(?:{KIND_WORDS[kind]})[ ~\u00a0]*({num}(?![\d.]\d|,\d{{3}})(?:{SEP}{item})*)"
    )


CITE = {k: _cite_re(k) for k in KIND_WORDS}
SOURCE_WORD = re.compile(r"(?<![\w-])(SPEC|paper(?:'s)?)(?![\w-])", re.I)


def sentence_start(text: str, pos: int) -> int:
    """Where the sentence holding ``pos`` starts: after a blank line or a docstring's
    quotes, or after a full stop that ends a sentence (not an abbreviation like ``Eq.``);
    at most 400 characters back."""
    base = max(text.rfind("\n\n", 0, pos), text.rfind('"""', 0, pos), pos - 400, 0)
    start = base
    for m in re.finditer(r"[.!?](?=\s)", text[base:pos]):
        end = base + m.end()
        if any(text[max(0, end - 6) : end].endswith(a) for a in ABBREVIATIONS):
            continue
        start = end
    return start


def enclosing_parens(text: str, pos: int) -> str:
    """The text of the innermost parenthesis around ``pos`` on its line (or '')."""
    line_start = text.rfind("\n", 0, pos) + 1
    line_end = text.find("\n", pos)
    line_end = len(text) if line_end < 0 else line_end
    depth, open_at = 0, None
    for i in range(pos - 1, line_start - 1, -1):
        c = text[i]
        if c == ")":
            depth += 1
        elif c == "(":
            if depth == 0:
                open_at = i
                break
            depth -= 1
    if open_at is None:
        return ""
    depth = 0
    for j in range(pos, line_end):
        if text[j] == "(":
            depth += 1
        elif text[j] == ")":
            if depth == 0:
                return text[open_at : j + 1]
            depth -= 1
    return text[open_at:line_end]


def numbers_of(kind: str, listed: str) -> tuple[list[str], list[tuple[str, str]]]:
    """The numbers of one citation (``'D1–D5, D7'`` -> ``['D1', 'D5', 'D7']``) and its
    ranges (``[('D1', 'D5')]``)."""
    body = re.sub(rf"(?:{KIND_WORDS[kind]})[ ~\u00a0]*", "", listed)
    parts = re.split(rf"({SEP})", body)
    nums, ranges = [], []
    for i in range(0, len(parts), 2):
        n = parts[i].strip()
        if kind == "section" and i > 0 and re.fullmatch(r"\d{1,2}", n) and "." in parts[i - 2]:
            n = parts[i - 2].strip().rsplit(".", 1)[0] + "." + n  # "§3.8–9"
        nums.append(n)
        if i > 0 and parts[i - 1].strip() in RANGE_SEP:
            ranges.append((nums[-2], n))
    return nums, ranges


class Ref:
    def __init__(self, path: Path, text: str, kind: str, m: re.Match, nums: list[str], ranges):
        self.path, self.kind, self.nums, self.ranges = path, kind, nums, ranges
        self.start, self.end = m.start(), m.end()
        self.text = m.group(0)
        self.line = text.count("\n", 0, m.start()) + 1
        ls = text.rfind("\n", 0, m.start()) + 1
        le = text.find("\n", m.end())
        self.line_text = text[ls : (len(text) if le < 0 else le)]
        self._text, self._ls, self._le = text, ls, (len(text) if le < 0 else le)

    def around(self, before: int = 90, after: int = 90) -> str:
        """The citation with ``before``/``after`` characters of its line either side."""
        return self._text[max(self._ls, self.start - before) : min(self._le, self.end + after)]

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}: {self.text!r} in {self.line_text.strip()[:160]!r}"


def is_paper_reference(text: str, kind: str, m: re.Match, nums: list[str]) -> bool:
    if kind in ("equation", "figure", "appendix"):
        return True
    if kind == "table" and any(re.fullmatch(r"[A-G]\d+", n) for n in nums):
        return True
    if kind == "section" and any(re.match(r"[A-G](\.|$)", n) for n in nums):
        return True
    start = sentence_start(text, m.start())
    words = list(SOURCE_WORD.finditer(text, start, m.start()))
    nearest = words[-1].group(1).lower() if words else None
    if nearest == "spec":
        return False
    if kind == "table":
        return True
    if nearest is not None:  # paper / paper's
        return True
    paren = enclosing_parens(text, m.start())
    return bool(paren) and bool(
        CITE["equation"].search(paren) or CITE["figure"].search(paren) or CITE["appendix"].search(paren)
    )


def references() -> list[Ref]:
    refs = []
    for path in scanned_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        for kind, pat in CITE.items():
            for m in pat.finditer(text):
                nums, ranges = numbers_of(kind, m.group(1))
                if is_paper_reference(text, kind, m, nums):
                    ref = Ref(path, text, kind, m, nums, ranges)
                    if not kept(path, ref.line_text):
                        refs.append(ref)
    return refs


REFS = references()


def test_kept_old_labels_still_exist():
    """Each exception of ``KEPT`` names a line that is still there (else drop it)."""
    for f, t in KEPT:
        lines = [ln.strip() for ln in (ROOT / f).read_text(encoding="utf-8").splitlines()]
        assert t in lines, (f, t)


def test_the_scan_finds_citations():
    kinds = {r.kind for r in REFS}
    assert {"table", "equation", "figure", "appendix", "section"} <= kinds
    assert len(REFS) > 100


def test_not_paper_references():
    """What the patterns leave alone: SPEC's sections, a book's section, a range of ids."""
    sample = "SPEC §8; paper §3.10, App. E. Lamb (Hydrodynamics, §373). See SPEC §2, §7."
    found = []
    for kind, pat in CITE.items():
        for m in pat.finditer(sample):
            nums, _ = numbers_of(kind, m.group(1))
            if is_paper_reference(sample, kind, m, nums):
                found.append((kind, tuple(nums)))
    assert sorted(found) == [("appendix", ("E",)), ("section", ("3.10",))]
    nums, ranges = numbers_of("equation", "D1–D5, D7")
    assert nums == ["D1", "D5", "D7"] and ranges == [("D1", "D5")]


# --- 1. every citation resolves ----------------------------------------------------------


def test_every_paper_citation_resolves():
    bad = []
    for r in REFS:
        known = NUMBERS[r.kind]
        for n in r.nums:
            n0 = re.sub(r"[a-z]$", "", n) if r.kind == "section" else n
            if n0 not in known:
                bad.append(f"{r.where()}: no paper {r.kind} {n}")
        for a, b in r.ranges:
            if r.kind in ("table", "equation", "figure") and a[:1].isalpha() != b[:1].isalpha():
                bad.append(f"{r.where()}: range {a}-{b} crosses the main text and an appendix")
    assert not bad, "citations of items the paper does not have:\n" + "\n".join(bad)


# --- 2. the audited items: no old number beside the subject ------------------------------

#: (kind, old number, what the old number was used for, the item it is, the paper's number
#: [, characters before, characters after]). A citation of ``old`` (as a single number or a
#: range end) whose context on its line (90 characters either side unless given) matches
#: the subject is the old, wrong numbering.
OLD_NUMBERS = [
    ("table", "3", r"partition|\bsplits?\b|73[,_ ]?000|rows per", "tab:frozen_splits", "4"),
    ("equation", "E7", r"J_?\{?dir|directional|N_beta|N_β|tau|τ", "eq:directional_objective", "E9"),
    ("equation", "E8", r"scaled|normalis|normaliz|\[0, ?1\]|representative|freez|frozen", "eq:objective_normalization_selection", "E11"),
    ("equation", "E10", r"representative|freez|frozen|farthest", "eq:farthest_point_selection", "E13"),
    ("equation", "E11", r"NRMSE|truth|external|verif|ddof|R2|R²", "eq:external_metrics", "F3"),
    ("equation", "E4", r"screen", "eq:support_load_constraints", "E6"),
    ("equation", "E5", r"objective|J_D", "eq:drag_objective", "E7"),
    ("equation", "14", r"score|select|composite", "eq:model_selection_score_main", "12"),
    ("equation", "B7", r"ddof|standard deviation|\bsd\b|spread|sigma", "eq:ensemble_estimators_appendix", "B8"),
    ("equation", "B11", r"select|rank|NRMSE|boundary", "eq:rank_quality_appendix", "B12"),
    ("equation", "B4", r"joint training|fit|train", "eq:joint_training_loss_appendix", "B7"),
    ("equation", "B6", r"^#+ Training", "eq:joint_training_loss_appendix", "B7"),  # "## Training (Eq. B1–B6)"
    ("equation", "8", r"learned|targets", "eq:learned_outputs", "7"),
    ("equation", "10", r"decoder|identit", "eq:moment_decoder_main", "9"),
    ("equation", "11", r"full features", "eq:full_feature_vector", "10", 30, 0),
    ("equation", "12", r"similarity", "eq:similarity_feature_vector", "11", 40, 0),
    ("figure", "4", r"OOD|ood_map|aspect ratio", "fig:ood_map", "6"),
    ("figure", "17", r"coexist", "fig:directional_sign_coexistence", "18"),
    ("figure", "22", r"realis|realiz|Pareto|nondomin", "fig:external_realized_pareto", "26"),
    ("figure", "8", r"evaluate|Table 5|Tables 5", "fig:model_benchmark", "9"),
    ("section", "3.4", r"partition|split|seal|information", "sec:data_partitioning", "3.5"),
    ("section", "3.5", r"surrogate|ensemble|network|MLP|dual|train", "sec:physics_surrogate", "3.6"),
    ("section", "3.7", r"calibrat|conformal|support", "sec:conformal_method", "3.8"),
    ("section", "3.8", r"Mondrian|support", "sec:support_method", "3.9", 30, 5),
    ("section", "3.9", r"search|robust|optimi|screen", "sec:robust_optimization", "3.10"),
    ("section", "5", r"future work", "sec:limitations", "6"),
    ("appendix", "F", r"sensitiv|ablation|scenario", "app:sensitivity", "G"),
    ("appendix", "A", r"OOD", "sec:data_partitioning", "3.5"),
]


def test_old_numbers_table_is_consistent():
    """Each audited item's new number is the one ``paper_items.json`` gives its label."""
    by_label = {it["label"]: it for it in ITEMS if it["label"]}
    for _kind, old, _subject, label, new, *_window in OLD_NUMBERS:
        assert by_label[label]["number"] == new, (label, by_label[label]["number"], new)
        assert old != new


@pytest.mark.parametrize("entry", OLD_NUMBERS, ids=[f"{e[0]}-{e[1]}" for e in OLD_NUMBERS])
def test_no_old_number_beside_its_subject(entry):
    kind, old, subject, label, new = entry[:5]
    before, after = entry[5:7] if len(entry) > 5 else (90, 90)
    pat = re.compile(subject, re.I | re.M)
    bad = []
    for r in REFS:
        if r.kind != kind or old not in r.nums:
            continue
        # a range that ends at the old number from below and covers the new one
        # (e.g. "E7–E9" for the three objectives) is not the old numbering
        if any(old == a and _covers(a, b, new) for a, b in r.ranges):
            continue
        if pat.search(r.around(before, after)):
            bad.append(r.where())
    assert not bad, f"paper {kind} {old} cited for {label} (the paper's {new}):\n" + "\n".join(bad)


def _covers(a: str, b: str, n: str) -> bool:
    """Whether the range ``a``-``b`` holds ``n`` (``E7``-``E9`` holds ``E9``; ``3.8``-``3.9``
    holds ``3.9``)."""

    def key(x):
        m = re.fullmatch(r"([A-G]?)(\d+(?:\.\d+)*)", x)
        return (m.group(1), tuple(int(k) for k in m.group(2).split("."))) if m else None

    ka, kb, kn = key(a), key(b), key(n)
    return bool(ka and kb and kn) and ka[0] == kb[0] == kn[0] and ka[1] <= kn[1] <= kb[1]


#: The old labels a grep must not find at all in the scanned files (whatever their
#: context): items the paper does not have, and ranges of the old numbering.
FORBIDDEN = [
    r"Table E1\b", r"Table F3\b", r"Tables? F3\b", r"Eq\. D9\b", r"\bD1[–-]D5, D9\b", r"§3\.11\b",
    r"Eq\. E5[–-]E7\b", r"Eq\. E2[–-]E4\b", r"Eq\. E2[–-]E7\b", r"E8[–-]E10\b", r"Eq\. B8[–-]B11\b",
    r"Eq\. B1[–-]B6\b", r"Eq\. B3[–-]B4\b", r"Eq\. 9[–-]10\b", r"§3\.5[–-]3\.6\b", r"§3\.7[–-]3\.8\b",
    r"Figs\. 8[–-]14\b", r"Figs\. 8[–-]9\b", r"Figs\. 10[–-]14\b", r"Tables 3 and 5\b", r"F3 row\b",
]


def test_no_old_labels():
    bad = []
    for path in scanned_files():
        for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if kept(path, line):
                continue
            for pat in FORBIDDEN:
                if re.search(pat, line):
                    bad.append(f"{path.relative_to(ROOT)}:{i}: {pat!r} in {line.strip()[:160]!r}")
    assert not bad, "old labels of the paper's items:\n" + "\n".join(bad)
