"""The paper's own numbering of its sections, appendices, tables, figures and equations.

Reads the paper's LaTeX source (the seed, ``/work/shared/seed/000_*.txt`` by default) and
numbers its items the way LaTeX with the seed's class (``sn-jnl``) and packages does, in
the order of their environments:

* ``\\section``/``\\subsection``/``\\subsubsection`` in the main text: 1, 2.3, 3.6.1 ...
  (starred headings are not numbered); inside ``\\begin{appendices}`` (or after
  ``\\appendix``) sections are lettered A, B, ... and their subsections A.1, A.2 ...;
* ``table``/``table*`` and ``figure``/``figure*`` environments: 1, 2, ... in the main text,
  and per appendix letter inside the appendices (Table A1, A2, ..., F1, G1 ...: the class
  resets these counters at each appendix section); ``subfigure`` panels carry the number
  of their enclosing figure and are not counted;
* numbered equations: every ``equation`` environment gets one number (its inner
  ``aligned``/``cases``/matrix lines do not count); every line of an ``align``,
  ``gather``, ``multline`` or ``eqnarray`` (non-starred) gets one unless it carries
  ``\\nonumber``/``\\notag``; starred environments and ``\\[ \\]`` get none. Main text 1,
  2, ...; per appendix letter inside the appendices (Eq. E1, E2, ...).

Each item has its kind, number, ``\\label`` (if any), the source line and a few words of
subject: the heading, or the first words of the caption (for equations, the label's
words). Writes ``tests/data/paper_items.json``, which ``tests/test_paper_references.py``
checks the project's citations of the paper against.

    python bench/paper_items.py [--seed PATH] [--out tests/data/paper_items.json]
"""

from __future__ import annotations

import argparse
import glob
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tests" / "data" / "paper_items.json"
SEED_GLOB = "/work/shared/seed/000_*.txt"

FLOATS = {"table": "table", "table*": "table", "figure": "figure", "figure*": "figure"}
SINGLE_EQ = {"equation"}
MULTI_EQ = {"align", "gather", "multline", "eqnarray", "flalign", "alignat"}
SECTION_LEVELS = {"section": 1, "subsection": 2, "subsubsection": 3}
SUBJECT_WORDS = 7

TOKEN = re.compile(
    r"\\(begin|end)\s*\{([^}]*)\}"
    r"|\\(section|subsection|subsubsection)(\*?)\s*(?:\[[^\]]*\])?\s*\{"
    r"|\\(label|caption)\s*(?:\[[^\]]*\])?\s*\{"
    r"|\\(appendix)(?![A-Za-z])"
    r"|\\(nonumber|notag)(?![A-Za-z])"
    r"|\\(tag)\*?\s*\{"
    r"|(\\\\)"
)


def strip_comments(text: str) -> str:
    """Drop ``%`` comments (an unescaped ``%`` to the end of its line, keeping the line
    break so that line numbers stay right) and ``comment`` environments."""
    out = []
    for line in text.split("\n"):
        m = re.search(r"(?<!\\)%", line)
        out.append(line[: m.start()] if m else line)
    text = "\n".join(out)
    return re.sub(
        r"\\begin\{comment\}.*?\\end\{comment\}",
        lambda m: "\n" * m.group(0).count("\n"),
        text,
        flags=re.S,
    )


def braced(text: str, start: int) -> tuple[str, int]:
    """The content of the brace group whose ``{`` is just before ``start``, and the index
    after its closing brace."""
    depth, i = 1, start
    while i < len(text):
        c = text[i]
        if c == "\\":
            i += 2
            continue
        if c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
            if depth == 0:
                return text[start:i], i + 1
        i += 1
    raise ValueError(f"unbalanced brace group at offset {start}")


def plain_words(latex: str, n: int = SUBJECT_WORDS) -> str:
    """The first ``n`` words of a heading or caption, with the LaTeX markup stripped."""
    s = re.sub(r"\\(cite|ref|eqref|label)\s*\{[^}]*\}", "", latex)
    s = re.sub(r"\$[^$]*\$", lambda m: re.sub(r"[\\{}^_$]|mathrm|rm", "", m.group(0)), s)
    s = re.sub(r"\\[A-Za-z]+\*?", " ", s)
    s = s.replace("~", " ").replace("{", "").replace("}", "").replace("``", '"')
    s = s.replace("''", '"')
    words = s.split()
    text = " ".join(words[:n])
    return text + (" ..." if len(words) > n else "")


def label_words(label: str) -> str:
    return re.sub(r"^(eq|tab|fig|sec|app):", "", label).replace("_", " ")


def parse(text: str) -> list[dict]:
    text = strip_comments(text)
    begin = text.find("\\begin{document}")
    end = text.find("\\end{document}")
    body_start = begin if begin >= 0 else 0
    # the bibliography (and anything pasted after it) numbers nothing of the paper's
    m = re.search(r"\\bibliography\s*\{", text[body_start:])
    body_end = body_start + m.start() if m else (end if end >= 0 else len(text))

    items: list[dict] = []
    sec = [0, 0, 0]  # section, subsection, subsubsection counters
    appendix = False
    counters = {"table": 0, "figure": 0, "equation": 0}
    stack: list[tuple[str, dict | None]] = []  # (environment, item it numbers)
    eq_line: dict | None = None  # the current numbered line of a multi-line environment

    def line_of(pos: int) -> int:
        return text.count("\n", 0, pos) + 1

    def prefix() -> str:
        return chr(ord("A") + sec[0] - 1) if appendix else ""

    def new_item(kind: str, pos: int) -> dict:
        counters[kind] += 1
        item = {
            "kind": kind,
            "number": f"{prefix()}{counters[kind]}",
            "label": None,
            "subject": "",
            "line": line_of(pos),
            "appendix": prefix() or None,
        }
        items.append(item)
        return item

    def open_eq_line(env: str, pos: int) -> dict:
        item = new_item("equation", pos)
        item["environment"] = env
        return item

    pos = body_start
    while True:
        m = TOKEN.search(text, pos, body_end)
        if not m:
            break
        pos = m.end()
        if m.group(1):  # \begin / \end
            kind, env = m.group(1), m.group(2).strip()
            if kind == "begin":
                if env == "appendices":
                    appendix, sec = True, [0, 0, 0]
                    stack.append((env, None))
                    continue
                item = None
                if env in FLOATS and not any(e in FLOATS for e, _ in stack):
                    item = new_item(FLOATS[env], m.start())
                    item["environment"] = env
                elif env in SINGLE_EQ and not _in_math(stack):
                    item = new_item("equation", m.start())
                    item["environment"] = env
                elif env in MULTI_EQ and not _in_math(stack):
                    eq_line = open_eq_line(env, m.start())
                    item = eq_line
                stack.append((env, item))
            else:
                if env == "appendices":
                    while stack and stack[-1][0] != "appendices":
                        stack.pop()
                    if stack:
                        stack.pop()
                    continue
                if stack and stack[-1][0] == env:
                    stack.pop()
                if env in MULTI_EQ:
                    # a \\ just before \end opens no new line
                    if eq_line is not None and "_opened_at" in eq_line:
                        if not text[eq_line["_opened_at"] + 2 : m.start()].strip():
                            eq_line["unnumbered"] = True
                    eq_line = None
            continue
        if m.group(3):  # a heading
            level_name, star = m.group(3), m.group(4)
            title, pos = braced(text, m.end())
            if star:
                continue
            level = SECTION_LEVELS[level_name]
            sec[level - 1] += 1
            for k in range(level, 3):
                sec[k] = 0
            if level == 1 and appendix:
                counters = {"table": 0, "figure": 0, "equation": 0}
            head = prefix() if appendix else str(sec[0])
            number = ".".join([head] + [str(n) for n in sec[1:level]])
            items.append(
                {
                    "kind": "appendix" if appendix and level == 1 else "section",
                    "number": number,
                    "label": None,
                    "subject": plain_words(title),
                    "line": line_of(m.start()),
                    "appendix": prefix() or None,
                    "level": level,
                }
            )
            continue
        if m.group(5):  # \label or \caption
            what = m.group(5)
            arg, pos = braced(text, m.end())
            owner = _owner(stack, items)
            if what == "caption":
                if owner is not None and owner["kind"] in ("table", "figure"):
                    owner["subject"] = plain_words(arg)
                continue
            if owner is None:
                continue
            if owner["kind"] in ("table", "figure", "equation", "section", "appendix"):
                if owner["label"] is None:
                    owner["label"] = arg.strip()
                    if owner["kind"] == "equation":
                        owner["subject"] = label_words(arg.strip())
            continue
        if m.group(6):  # \appendix
            appendix, sec = True, [0, 0, 0]
            continue
        if m.group(7):  # \nonumber / \notag on a line of a multi-line environment
            if stack and stack[-1][0] in MULTI_EQ and eq_line is not None:
                eq_line["unnumbered"] = True
            continue
        if m.group(8):  # \tag{...}: the line is numbered by hand
            arg, pos = braced(text, m.end())
            owner = _owner(stack, items)
            if owner is not None and owner["kind"] == "equation":
                owner["tag"] = arg
            continue
        if m.group(9):  # \\ : a new line of the innermost multi-line environment
            if stack and stack[-1][0] in MULTI_EQ:
                env = stack[-1][0]
                eq_line = open_eq_line(env, m.start())
                eq_line["_opened_at"] = m.start()
                stack[-1] = (env, eq_line)
            continue

    # drop the lines that get no number (\nonumber, or an empty line after a final \\),
    # then number the equations again
    items = [it for it in items if not it.get("unnumbered")]
    items = _renumber_equations(items)
    for it in items:
        it.pop("tag", None)
        it.pop("_opened_at", None)
    return items


def _in_math(stack: list[tuple[str, dict | None]]) -> bool:
    return any(e in SINGLE_EQ or e in MULTI_EQ for e, _ in stack)


def _owner(stack: list[tuple[str, dict | None]], items: list[dict]) -> dict | None:
    """What a ``\\label``/``\\caption`` here belongs to: the innermost numbered
    environment; a subfigure's own caption and label belong to no item; outside any
    numbered environment, the latest heading."""
    for env, item in reversed(stack):
        if env in ("subfigure", "subtable"):
            return None
        if item is not None:
            return item
    for it in reversed(items):
        if it["kind"] in ("section", "appendix"):
            return it
    return None


def _renumber_equations(items: list[dict]) -> list[dict]:
    """Number the equations again after unnumbered lines were dropped: 1, 2, ... in the
    main text, per appendix letter inside the appendices."""
    count: dict[str | None, int] = {}
    for it in items:
        if it["kind"] != "equation":
            continue
        key = it["appendix"]
        count[key] = count.get(key, 0) + 1
        it["number"] = f"{key or ''}{count[key]}"
        if it.get("environment") in MULTI_EQ and not it["subject"]:
            it["subject"] = f"line of a multi-line {it['environment']}"
    return items


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", default=None, help="the paper's LaTeX source")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args()
    seed = args.seed or sorted(glob.glob(SEED_GLOB))[0]
    text = Path(seed).read_text(encoding="utf-8")
    items = parse(text)
    doc = {
        "source": Path(seed).name,
        "generated_by": "bench/paper_items.py",
        "numbering": (
            "the paper's own, in the order of its LaTeX environments: main-text sections "
            "1, 2.3, 3.6.1; appendices lettered A.. with subsections A.1; tables, figures "
            "and equations 1, 2, ... in the main text and per appendix letter (A1, A2, "
            "... F1, G3) in the appendices; every numbered line of an align counts"
        ),
        "items": items,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    kinds: dict[str, int] = {}
    for it in items:
        kinds[it["kind"]] = kinds.get(it["kind"], 0) + 1
    print(f"{out}: {len(items)} items {kinds}")


if __name__ == "__main__":
    main()
