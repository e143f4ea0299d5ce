"""Assemble the report: ``report/index.html`` (self-contained, figures as data URIs,
no scripts, no external resources) and ``report/summary.md`` (the same tables).

Only :func:`write_report` touches the filesystem; both files are written atomically,
and only after every table and figure has been built.
"""

from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from wingopt import __version__
from wingopt.conventions import method_key
from wingopt.errors import command
from wingopt.pipeline.proclock import WorkspaceLock
from wingopt.pipeline import store
from wingopt.pipeline.store import write_text_atomic
from wingopt.report.data import coverage_at_95
from wingopt.report.differences import differences, setting_differences
from wingopt.report.names import MODEL_NAMES, method_name
from wingopt.report.plot import Plot, png, style
from wingopt.report.registry import Item
from wingopt.report.sections import SECTIONS
from wingopt.report.study import NotCommitted, Study
from wingopt.report.table import Table

REPORT_DIR = "report"
LIBRARIES = ("numpy", "scipy", "torch", "lightgbm", "pyarrow", "matplotlib", "moocore")

@dataclass
class Report:
    study: Study
    tables: dict[str, Table] = field(default_factory=dict)
    images: dict[str, tuple[Plot, bytes]] = field(default_factory=dict)
    unavailable: dict[str, str] = field(default_factory=dict)  # item -> why it is not shown
    # the page's text parts, built once for both formats
    headline: list[tuple[str, str]] = field(default_factory=list)
    status_note: str = ""
    differences: list[tuple[str, str, str]] = field(default_factory=list)
    settings: list[tuple[str, str, str]] = field(default_factory=list)
    provenance: list[dict] = field(default_factory=list)
    versions: list[tuple[str, str]] = field(default_factory=list)

    @property
    def figure_count(self) -> int:
        return len(self.images)


def source_label(source: str) -> str:
    """``"paper Table 6"``, or the source as it is for an item beyond the paper."""
    return source if source.startswith("beyond the paper") else f"paper {source}"


def _attempt(rep: Report, key: str, needs: tuple[str, ...], make):
    """``make()``, or None with the reason recorded: a stage has not run, or its locked
    artifacts lack what the item needs (e.g. written by another wingopt version). A
    builder returns None itself for an item that does not apply to the study (the
    optimiser's, when search wrote no comparison): it is left out, not listed as missing;
    ``build`` leaves the optimiser's items out of a faithful study altogether."""
    lacking = [n for n in needs if not rep.study.has(n)]
    if lacking:
        rep.unavailable[key] = "needs stage(s) " + ", ".join(lacking)
        return None
    try:
        return make()
    except NotCommitted:
        rep.unavailable[key] = "needs the study's artifact tables; only its lock and metrics are committed"
        return None
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        rep.unavailable[key] = f"cannot be built from this study's artifacts ({type(exc).__name__}: {exc})"
        return None


def build(study: Study) -> Report:
    """Every table and figure the study's locked stages allow, section by section in the
    order each section's registry declares them."""
    rep = Report(study)
    with style():
        for section in SECTIONS:
            for item in section.items:
                if item.applies(study):
                    _add(rep, item)
    rep.headline, rep.status_note, rep.provenance, rep.versions = (_headline(rep), _status_note(rep),
                                                                   _provenance(rep), _versions())
    rep.differences, rep.settings = differences(study), setting_differences(study)
    return rep


def _add(rep: Report, item: Item) -> None:
    """Build one item of a section's registry into the report (or record why it is missing)."""
    made = _attempt(rep, item.key, item.needs, lambda: item.builder(rep.study))
    if made is None:
        return
    if item.kind == "table":
        rep.tables[item.key] = made
    else:
        rep.images[item.key] = (made, png(made))
        made.figure.clear()


def write_report(workspace: Path) -> tuple[Path, Path, Report]:
    """Check the workspace's lock, build the report and write both files; returns their
    paths and the report. Holds the workspace lock so no stage writes meanwhile."""
    workspace = store.workspace_path(workspace)
    Study.require(workspace)
    with WorkspaceLock(workspace):
        rep = build(Study.load(workspace))
        page, summary = to_html(rep), to_markdown(rep)
        folder = workspace / REPORT_DIR
        write_text_atomic(folder / "summary.md", summary, workspace=workspace)
        write_text_atomic(folder / "index.html", page, workspace=workspace)
    return folder / "index.html", folder / "summary.md", rep


# ------------------------------------------------------------------------ shared

def _headline(rep: Report) -> list[tuple[str, str]]:
    s = rep.study
    items = [("Preset", s.preset + (f" ({', '.join(s.overrides)})" if s.overrides else "")),
             ("Stages locked", f"{len(s.lock.stages)} of {len(s.stage_order)}")]
    if s.has("generate"):
        g = s.m("generate")
        items.append(("Database", f"{g['n_cases']:,} solver cases, {g['lattice']['n_chord']} x "
                                  f"{g['lattice']['n_span']} lattice"))
    if s.has("train"):
        items.append(("Selected surrogate", MODEL_NAMES.get(s.m("train")["selected"], s.m("train")["selected"])))
    if s.has("evaluate"):
        items += _coverage_headline(s)
    if s.has("search"):
        m = s.m("search")
        items.append(("Search", f"{m['feasible']:,} hard-feasible and {m['nondominated']:,} nondominated of "
                                f"{m['n_geometries']:,} geometries"))
    if s.has("verify", "freeze"):
        v = s.m("verify")
        cert = s.json("freeze.certificate")["certificate"] if s.artifacts else s.m("search")["certificate"]
        key = method_key(cert["method"], cert["level"])
        name = method_name(cert["method"])
        items.append(("Verification", f"{v['n_runs']} runs: joint coverage of the frozen certificate "
                                      f"({name} {cert['level']:.0%}) "
                                      f"{v['joint_coverage'].get(key, float('nan')):.2%}, hard "
                                      f"constraints {v['constraints']['all']}/{v['n_runs']}, bounds met "
                                      f"{min(v['bounds_ok'].values())}/{v['n_designs']}"))
    return items


def _coverage_headline(s: Study) -> list[tuple[str, str]]:
    """Sealed-test joint coverage of the global joint interval (the paper's certificate) and,
    where the search was certified by another method (``search.certificate``), of that one:
    each labelled by its method, so the global interval is never called the search's."""
    cov, level = coverage_at_95(s)
    g = cov["global_joint"]
    method = s.m("search").get("certificate", {}).get("method", "global_joint")
    same = method == "global_joint"
    items = [(f"Global joint coverage ({level:.0%})" + (", the search's certificate" if same and s.has("search")
                                                        else ""), f"ID {g['id']:.2%}, OOD {g['ood']:.2%}")]
    if not same:
        name = method_name(method)
        c = cov.get(method)
        if c is None:
            items.append((f"Search certificate ({name})", "no sealed-test coverage in evaluate"))
        else:
            nc = c.get("ood_not_certifiable", 0.0)
            items.append((f"Search certificate joint coverage ({name}, {level:.0%})",
                          f"ID {c['id']:.2%}, OOD {c['ood']:.2%}" + (f" ({nc:.1%} of OOD not certifiable)" if nc else "")))
    return items


def _status_note(rep: Report) -> str:
    s = rep.study
    parts = []
    if s.missing:
        parts.append("The study is incomplete: stage(s) " + ", ".join(s.missing) + " have not run; the tables and "
                     "figures that need them are listed as missing.")
    if s.stale:
        parts.append("Stale stage(s) " + ", ".join(s.stale) + ": their locked results are shown, but the current "
                     f"settings or inputs would change them (see `{command('status', s.workspace)}`).")
    return " ".join(parts)


def _provenance(rep: Report) -> list[dict]:
    s = rep.study
    rows = []
    for name in s.stage_order:
        e = s.lock.stages.get(name)
        if e is None:
            rows.append({"stage": name, "state": "missing"})
            continue
        rows.append({"stage": name, "state": s.states.get(name, "?"), "params_hash": e.params_hash,
                     "package_version": e.package_version, "finished": e.finished, "params": e.params,
                     "outputs": [(o.artifact, o.content_hash, o.seal) for o in e.outs]})
    return rows


def _versions() -> list[tuple[str, str]]:
    out = [("wingopt", __version__)]
    for lib in LIBRARIES:
        try:
            out.append((lib, metadata.version(lib)))
        except metadata.PackageNotFoundError:
            out.append((lib, "not installed"))
    return out


# -------------------------------------------------------------------------- HTML

CSS = """
body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;margin:0;color:#222;background:#fafafa;font-size:14px}
header{background:#14365d;color:#fff;padding:18px 32px}header h1{margin:0 0 4px;font-size:24px}
nav{background:#fff;border-bottom:1px solid #ddd;padding:8px 32px;position:sticky;top:0}
nav a{margin-right:16px;color:#14365d;text-decoration:none;font-weight:bold}
main{padding:8px 32px 40px;max-width:1200px}
section{margin-top:28px}h2{border-bottom:2px solid #14365d;padding-bottom:4px;color:#14365d}
h3{margin:22px 0 6px}
table{border-collapse:collapse;margin:6px 0;background:#fff;font-size:12.5px}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}th{background:#eef2f7}
td.n{text-align:right;font-variant-numeric:tabular-nums}td.h{font-family:monospace;font-size:11.5px}
td.paper,th.paper{background:#f6f1e4;color:#5a4a1f}
p.note{color:#555;font-size:12.5px;max-width:1000px;margin:4px 0 0}
figure{margin:14px 0;background:#fff;border:1px solid #ddd;padding:8px;display:table;max-width:100%}
figure img{max-width:100%;height:auto;display:block}
figcaption{display:table-caption;caption-side:bottom;font-size:12.5px;color:#444;padding:4px 8px}
.missing{color:#8a1f11;background:#fbe9e7;border:1px solid #e0b4ae;padding:6px 10px;margin:10px 0}
.warn{color:#6b4e00;background:#fff4ce;border:1px solid #e6d190;padding:8px 12px;margin:12px 0}
dl.head{display:grid;grid-template-columns:220px auto;gap:3px 12px;margin:12px 0}dl.head dt{font-weight:bold}
dl.head dd{margin:0}pre{background:#f4f4f4;padding:8px;overflow-x:auto;font-size:11.5px}
details{margin:6px 0}code{font-size:12px}
"""

_E = html.escape
_NUMBER = re.compile(r"^[−+-]?[\d,]*\.?\d+(e[+-]?\d+)?%?( / [−+-]?[\d,]*\.?\d+%?)?$|^\d+/\d+$|^—$")


def _cls(i: int, cell: str, paper_columns: set[int]) -> str:
    """The CSS classes of a cell: right-aligned numbers, shaded paper values."""
    c = (["n"] if _NUMBER.match(cell) else []) + (["paper"] if i in paper_columns else [])
    return f' class="{" ".join(c)}"' if c else ""


def _html_table(t: Table) -> str:
    head = "".join(f'<th{" class=paper" if i in t.paper_columns else ""}>{_E(c.strip())}</th>'
                   for i, c in enumerate(t.columns))
    every = set(range(len(t.columns)))
    body = "".join("<tr>" + "".join(f"<td{_cls(i, c, every if j in t.paper_rows else t.paper_columns)}>{_E(c)}</td>"
                                    for i, c in enumerate(r)) + "</tr>" for j, r in enumerate(t.rows))
    note = f'<p class="note">{_E(t.note)}</p>' if t.note else ""
    return (f'<div class="table" id="table-{t.key}" data-table="{t.key}"><h3>{_E(t.title)} '
            f'<small>({_E(source_label(t.source))})</small></h3><table><thead><tr>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table>{note}</div>")


def _html_figure(key: str, plot: Plot, data: bytes) -> str:
    src = base64.b64encode(data).decode("ascii")
    return (f'<figure id="figure-{key}" data-figure="{key}"><img alt="{_E(plot.title)}" '
            f'src="data:image/png;base64,{src}"><figcaption><b>{_E(plot.title)}.</b> {_E(plot.caption)}</figcaption>'
            "</figure>")


def _html_missing(key: str, why: str) -> str:
    return f'<div class="missing" data-missing="{key}">{_E(key)}: not available; {_E(why)}</div>'


def _html_rows(rows, head, mono: tuple[int, ...] = ()) -> str:
    h = "".join(f"<th>{_E(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f'<td{" class=h" if i in mono else ""}>{_E(str(c))}</td>' for i, c in enumerate(r))
                + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>"


def _sections(rep: Report):
    """The page's sections that hold anything for this study (an optimiser section is
    empty, and left out, in a faithful study)."""
    shown = set(rep.tables) | set(rep.images) | set(rep.unavailable)
    return [sec for sec in SECTIONS if shown.intersection(sec.keys)]


def to_html(rep: Report) -> str:
    s = rep.study
    sections = _sections(rep)
    parts = [f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>wingopt study report: {_E(str(s.workspace))}"
             '</title><link rel="icon" href="data:,"><meta name=viewport content="width=device-width,initial-scale=1">'
             f"<style>{CSS}</style></head><body>",
             f"<header><h1>wingopt design-study report</h1><div>{_E(str(s.workspace))} · preset {_E(s.preset)} · "
             f"wingopt {_E(__version__)}</div></header><nav>"
             + "".join(f'<a href="#{sec.anchor}">{_E(sec.title)}</a>' for sec in sections)
             + '<a href="#differences">Differences</a><a href="#provenance">Provenance</a></nav><main>']
    parts.append('<section id="summary"><h2>Summary</h2><dl class="head">'
                 + "".join(f"<dt>{_E(k)}</dt><dd>{_E(v)}</dd>" for k, v in rep.headline) + "</dl>")
    note = rep.status_note
    if note:
        parts.append(f'<div class="warn" id="incomplete">{_E(note)}</div>')
    parts.append('<p class="note">Columns shaded beige hold the paper\'s published values. Every number comes '
                 "from the locked artifacts of this workspace (lock check passed when the page was written).</p>"
                 "</section>")
    for sec in sections:
        parts.append(f'<section id="{sec.anchor}"><h2>{_E(sec.title)}</h2>')
        for k in sec.keys:
            if k in rep.tables:
                parts.append(_html_table(rep.tables[k]))
            elif k in rep.images:
                parts.append(_html_figure(k, *rep.images[k]))
            elif k in rep.unavailable:
                parts.append(_html_missing(k, rep.unavailable[k]))
        parts.append("</section>")
    parts.append('<section id="differences"><h2>Differences from the paper</h2>'
                 + _html_rows(rep.differences, ("Aspect", "Paper", "This study")))
    settings = rep.settings
    if settings:
        parts.append("<h3>Settings that differ from the paper preset</h3>"
                     + _html_rows(settings, ("Parameter", "This study", "Paper preset")))
    parts.append("</section>")
    parts.append('<section id="provenance"><h2>Provenance</h2>')
    if s.lineage:
        parent = (s.lineage.get("parent") or {}).get("workspace")
        parts.append(f"<p>Lineage <code>{_E(str(s.lineage.get('id')))}</code>, created "
                     f"{_E(str(s.lineage.get('created')))}" + (f", follows {_E(parent)}" if parent else "") + ".</p>")
    parts.append("<p>Package versions: " + ", ".join(f"{_E(k)} {_E(v)}" for k, v in rep.versions) + ".</p>")
    prov = rep.provenance
    rows = [(r["stage"], "missing", "", "", "") if r["state"] == "missing" else
            (r["stage"], r["state"], r["params_hash"], r["package_version"], r["finished"]) for r in prov]
    parts.append('<div id="provenance-stages">' + _html_rows(rows, ("Stage", "State", "Params hash", "wingopt",
                                                                     "Finished"), mono=(2,)) + "</div>")
    outs = [(a, seal, h) for r in prov if r["state"] != "missing" for a, h, seal in r["outputs"]]
    parts.append("<h3>Artifacts</h3><p class=note>Content hashes as recorded in the lock; "
                 "<code>wingopt lock check --against</code> compares them with another study's lockfile.</p>"
                 '<div id="provenance-artifacts">' + _html_rows(outs, ("Artifact", "Seal", "Content hash"), mono=(2,))
                 + "</div>")
    for r in rep.provenance:
        if r["state"] != "missing":
            parts.append(f"<details><summary>{_E(r['stage'])} parameters</summary><pre>"
                         f"{_E(json.dumps(r['params'], indent=2, sort_keys=True))}</pre></details>")
    parts.append("</section></main></body></html>")
    return "".join(parts)


# ---------------------------------------------------------------------- Markdown

def _md_cell(x: str) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _md_rows(rows, head) -> str:
    lines = ["| " + " | ".join(_md_cell(c) for c in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _committed_line(s: Study) -> str:
    """The summary's first line for a study known from its committed files."""
    if s.artifact_root is None:
        return (f"Preset {s.preset}. Regenerated from the study's committed lock and metrics "
                "(`python bench/paper_scale_doc.py --write`); the items that need its artifact "
                "tables, and the figures, are not available.")
    return (f"Preset {s.preset}. Regenerated from the study's committed lock, metrics and the artifact tables "
            "committed beside them (each checked against the lock's sha256; `python bench/paper_scale_doc.py "
            "--write`); the items that need an artifact not committed (the database, the models, the search's "
            "full candidate tables) are not available.")


def to_markdown(rep: Report) -> str:
    s = rep.study
    out = [f"# wingopt design-study report: {s.workspace}", ""]
    out += ([f"Preset {s.preset}; wingopt {__version__}. The HTML page (`index.html`) has the figures.", ""]
            if s.artifacts else [_committed_line(s), ""])
    out += [f"- **{k}:** {v}" for k, v in rep.headline]
    note = rep.status_note
    if note:
        out += ["", f"> {note}"]
    for sec in _sections(rep):
        out += ["", f"## {sec.title}"]
        for k in sec.keys:
            if k in rep.tables:
                t = rep.tables[k]
                out += ["", f"### {t.title} ({source_label(t.source)})", "", _md_rows(t.rows, [c.strip() for c in t.columns])]
                if t.note:
                    out += ["", t.note]
            elif k in rep.images:
                where = "in index.html" if s.artifacts else "on the report page of the study; not in this summary"
                out += ["", f"*Figure: {rep.images[k][0].title}* ({where})"]
            elif k in rep.unavailable:
                out += ["", f"*{k}: not available; {rep.unavailable[k]}*"]
    out += ["", "## Differences from the paper", "", _md_rows(rep.differences, ("Aspect", "Paper", "This study"))]
    settings = rep.settings
    if settings:
        out += ["", "### Settings that differ from the paper preset", "",
                _md_rows(settings, ("Parameter", "This study", "Paper preset"))]
    out += ["", "## Provenance", ""]
    if s.artifacts:  # a committed study's summary must not depend on the machine that renders it
        out += ["Package versions: " + ", ".join(f"{k} {v}" for k, v in rep.versions), ""]
    rows = []
    for r in rep.provenance:
        if r["state"] == "missing":
            rows.append((r["stage"], "missing", "", ""))
        else:
            rows.append((r["stage"], r["state"], r["params_hash"][:16],
                         "; ".join(f"{a.split('.', 1)[1]} {h[:16]}" for a, h, _ in r["outputs"])))
    out += [_md_rows(rows, ("Stage", "State", "Params hash", "Outputs: content hash")), ""]
    return "\n".join(out)
