"""Regenerate the numeric tables of ``docs/paper-scale.md`` (and the stage table of
``docs/pipeline.md``) from committed data (issue 30, "Docs that cannot go stale").

Every generated block sits between two HTML comments::

    <!-- generated: bench/paper_scale_doc.py NAME -->
    ...
    <!-- end generated -->

and only the text between them is rewritten. The sources:

* ``docs/paper-scale.md``, ``comparison``: the committed metrics of the paper study
  (``lockfiles/paper-metrics/``) and of the ``paper-ext`` siblings
  (``lockfiles/paper-ext-five/``, ``paper-ext-seven/``, ``paper-ext/``); the paper column
  is the paper's published numbers, ``wingopt.report.paper`` (transcribed from its LaTeX);
* ``timings``: the stages' ``started`` / ``finished`` of ``lockfiles/paper-full-study.lock``
  and ``lockfiles/quick-full-study.lock``, and ``timing.seconds`` of ``lockfiles/paper-metrics/``;
* ``external``: the ``verify`` metrics of the four siblings and the weighted-search run;
* ``fresh-seed`` (``docs/paper-scale.md``), ``acquisition-rounds`` and
  ``acquisition-comparison`` (``docs/search.md``): the fresh-seed studies of
  ``lockfiles/seed-20261221/`` (``bench/fresh_seed_tables.py``);
* ``docs/pipeline.md``, ``stages``: the stage definitions (``stages/stages.toml`` through
  ``wingopt.pipeline.definitions.load_definitions``).

Usage::

    python bench/paper_scale_doc.py            # print the generated blocks
    python bench/paper_scale_doc.py --write    # rewrite the blocks in the docs
    python bench/paper_scale_doc.py --check    # exit 1 naming the first differing table and line
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
import fresh_seed_tables as fresh  # noqa: E402
from doc_format import DASH, f, hms, n, pct, runs, sec, table  # noqa: E402
LOCKFILES = ROOT / "lockfiles"
PAPER_SCALE = ROOT / "docs" / "paper-scale.md"
PIPELINE = ROOT / "docs" / "pipeline.md"
SEARCH = ROOT / "docs" / "search.md"
SCRIPT = "bench/paper_scale_doc.py"

BEGIN = re.compile(r"^<!-- generated: bench/paper_scale_doc\.py (?P<name>[\w-]+) -->$")
END = "<!-- end generated -->"

#: The studies of the comparison table, in column order: (label, metrics folder).
SIBLINGS = {
    "paper": "paper-metrics",
    "five": "paper-ext-five/metrics",
    "seven": "paper-ext-seven/metrics",
    "ext": "paper-ext/metrics",
}
EXTERNAL = {
    "paper": "paper-metrics",
    "five": "paper-ext-five/metrics",
    "seven": "paper-ext-seven/metrics",
    "ext": "paper-ext/metrics",
    "weighted": "paper-ext-weighted-search/metrics",
}

# ----------------------------------------------------------------------------- data

def metrics(folder: str, stage: str, lockfiles: Path = LOCKFILES) -> dict:
    return json.loads((lockfiles / folder / f"{stage}.json").read_text())


def lock(name: str, lockfiles: Path = LOCKFILES) -> dict:
    return json.loads((lockfiles / name).read_text())


def _t(stamp: str) -> datetime:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00"))


def stage_seconds(lk: dict) -> dict[str, float]:
    """Each stage's ``finished - started`` [s] from a lock."""
    return {n: (_t(s["finished"]) - _t(s["started"])).total_seconds() for n, s in lk["stages"].items()}


# ----------------------------------------------------------------------------- paper-scale.md

def comparison(lockfiles: Path = LOCKFILES) -> list[str]:
    from wingopt.report import paper as P

    M = {k: {s: metrics(v, s, lockfiles) for s in ("evaluate", "calibrate", "search", "verify", "freeze")}
         for k, v in SIBLINGS.items()}
    keys = list(SIBLINGS)
    exts = keys[1:]

    def each(fn, keys=keys):
        return [fn(M[k]) for k in keys]

    def same(fn):
        """The study's value, and ``same`` for each sibling whose value equals it."""
        base = fn(M["paper"])
        return [base] + [("same" if fn(M[k]) == base else fn(M[k])) for k in exts]

    def nrmse(m):
        e = m["evaluate"]["nrmse"]["physics_ensemble"]
        return f"{f(e['id'], 4)} / {f(e['ood'], 4)}"

    def ratio(m):
        e = m["evaluate"]["nrmse"]["physics_ensemble"]
        return f(e["ood"] / e["id"], 2)

    def cov(method):
        def g(m):
            c = m["evaluate"]["coverage"].get(method)
            if c is None:
                return DASH
            s = f"{f(c['id'], 4)} / {f(c['ood'], 4)}, {f(c['ood_width'], 4)}"
            if "ood_not_certifiable" in c:
                s += f", {pct(c['ood_not_certifiable'])}"
            return s
        return g

    def spread(m):
        p = m["evaluate"]["spread_error_correlation"]["pearson"]
        return f"{f(p['min'], 3)}–{f(p['max'], 3)}"

    def screens(m):
        s = m["search"]
        return f"{n(s['counts']['all'])} / {n(s['nondominated'])}"

    def trimmed(m):
        t = m["search"]["counts_trimmed"]
        return (f"{n(t['n_trimmed'])}; " + ", ".join(n(t[k]["count"]) for k in ("lift", "shear", "twist", "support"))
                + f", {n(t['all']['count'])}")

    def fronts(m):
        r = m["search"]["front_ranges"]
        return (f"{f(r['J_D'][0], 1)}–{f(r['J_D'][1], 1)}; {f(r['J_B'][0] / 1e3, 2)}–{f(r['J_B'][1] / 1e3, 2)}; "
                f"{f(r['J_dir'][0], 3)}–{f(r['J_dir'][1], 3)}")

    def gq(m):
        q = m["calibrate"]["quantiles"]
        return f"{f(q['global_90'], 5)} / {f(q['global_95'], 5)}"

    def sq(m):
        return ", ".join(f(x, 3) for x in m["calibrate"]["quantiles"]["support_95"])

    def thresholds(m):
        t = m["calibrate"]["support_thresholds"]
        return " / ".join(f(t[k], 6) for k in ("p50", "p80", "p95"))

    def far(m):
        s = m["calibrate"]["support"]
        ood = s["ood"]
        return (f"{n(ood['bin_shares'][-1] * ood['n'])} of {n(ood['n'])}; "
                f"{f(ood['max'], 3)} / {f(s['calibration']['max'], 3)}")

    def limits(m):
        q = m["search"]["load_limits"]["q95"]
        return f"{f(q['shear'], 6)} / {f(q['twist'], 6)} (twist about another axis)"

    def only_dir(m):
        return n(m["search"]["front_structure"]["nondominated_only_by_J_dir"])

    def scales(m):
        s = m["search"]["scales"]
        return f"{f(s['s_n_beta'], 1)}, {f(s['s_n_r'], 1)}"

    def external(m, bold=False):
        jc = m["verify"]["joint_coverage"]
        total = m["verify"]["n_runs"]
        s = runs(jc["global_joint_95"], total)
        if "support_normalised_95" in jc:
            sn = runs(jc["support_normalised_95"], total)
            s += f"; support-normalised {'**' + sn + '**' if bold else sn}"
        return s

    def f1(m):
        v = m["verify"]
        return f"{f(v['nrmse_mean'], 4)} / {f(v['nrmse_median'], 4)}"

    def feasible(m):
        v = m["verify"]
        b = v["bounds_ok"]
        return f"{v['hard_feasible_runs']}/{v['n_runs']}; {b['drag']}, {b['bending']}, {b['directional']}"

    def distinct(m):
        return str(m["freeze"]["distinct_named_designs"])

    def bold(s):
        return f"**{s}**"

    pe = P.BENCHMARK["physics_ensemble"]
    rows = [
        ["Table 5: ensemble NRMSE, ID / OOD", f"{f(pe[4], 4)} / {f(pe[5], 4)}",
         *each(nrmse, keys[:-1]), bold(nrmse(M["ext"]))],
        ["OOD / ID error", f(pe[5] / pe[4], 1), *each(ratio)],
        ["Table 6: global joint 95%, ID / OOD coverage, OOD width",
         "{:.4f} / {:.4f}, {:.4f}".format(*[P.COVERAGE["global_joint"][i] for i in (0, 1, 3)]),
         *each(cov("global_joint"))],
        ["Table 6: support-Mondrian 95%, ID / OOD coverage, OOD width",
         "{:.4f} / {:.4f}, {:.4f}".format(*[P.COVERAGE["support_mondrian"][i] for i in (0, 1, 3)]),
         *each(cov("support_mondrian"))],
        ["support_normalised 95%: ID / OOD coverage, OOD width, OOD not certifiable", DASH,
         *each(cov("support_normalised"))],
        ["weighted_joint 95%: ID / OOD coverage, OOD width, OOD not certifiable", DASH,
         *each(cov("weighted_joint"))],
        ["Spread–error correlation (Pearson, min–max over targets)",
         f"{f(P.SPREAD_ERROR[0], 3)}–{f(P.SPREAD_ERROR[1], 3)}", *each(spread)],
        ["Table 7: all screens / nondominated", f"{n(P.SCREENING['all'])} / {n(P.SCREENING['nondominated'])}",
         *each(screens)],
        ["Table 7 among trimmed geometries: trimmed; lift, shear, twist, support, all", DASH, *each(trimmed)],
        ["Front ranges J_D [N]; J_B [kN m]; J_dir (§4.3)",
         f"{f(P.FRONT_RANGES['J_D'][0], 2)}–{f(P.FRONT_RANGES['J_D'][1], 2)}; "
         f"{f(P.FRONT_RANGES['J_B'][0], 2)}–{f(P.FRONT_RANGES['J_B'][1], 2)}; "
         f"{DASH} (named four {f(P.J_DIR_NAMED[0], 3)}–{f(P.J_DIR_NAMED[1], 3)})", *each(fronts)],
        ["Global max-score quantile 90% / 95% (App. D)",
         f"{f(P.QUANTILES['global_90'], 5)} / {f(P.QUANTILES['global_95'], 5)}", *each(gq)],
        ["Support-Mondrian 95% quantiles, four bins (App. D)",
         ", ".join(f(x, 3) for x in P.SUPPORT_QUANTILES_95), *each(sq)],
        ["Support thresholds d20 p50 / p80 / p95 (§3.9, App. D)",
         " / ".join(f(P.SUPPORT_THRESHOLDS[k], 6) for k in ("p50", "p80", "p95")), *same(thresholds)],
        ["OOD rows in the most distant bin; largest d20 OOD / calibration (§4.2)",
         f"{n(P.OOD_FAR_BIN)} of {n(P.OOD_ROWS)}; {f(P.SUPPORT_MAX['ood'], 3)} / {f(P.SUPPORT_MAX['calibration'], 3)}",
         *same(far)],
        ["Root-shear / root-twist limits at Q95 (§3.10, App. G)",
         f"{P.LOAD_LIMITS['q95'][0]} / {P.LOAD_LIMITS['q95'][1]}", *same(limits)],
        ["Nondominated only because of J_dir", DASH, *each(only_dir)],
        ["Directional scales s_Nβ, s_Nr",
         f"{f(P.DIRECTIONAL_SCALES['s_n_beta'], 1)}, {f(P.DIRECTIONAL_SCALES['s_n_r'], 1)}", *same(scales)],
        ["Table 10: global 95% joint coverage of the 60 runs", f"{P.EXTERNAL_COVERAGE['global_joint_95']}/{P.N_RUNS}",
         *each(external, keys[:-1]), external(M["ext"], bold=True)],
        ["Table F1: external NRMSE mean / median",
         f"{f(P.TARGETS_SUMMARY['nrmse_mean'], 4)} / {f(P.TARGETS_SUMMARY['nrmse_median'], 4)}", *each(f1)],
        ["Hard-feasible runs; bounds met (drag, bending, directional)",
         f"{P.CONSTRAINTS['all']}/{P.N_RUNS}; {P.BOUNDS_OK['drag']}, {P.BOUNDS_OK['bending']}, "
         f"{P.BOUNDS_OK['directional']}", *each(feasible)],
        ["Four named roles: distinct designs", str(len({r[0] for r in P.REPRESENTATIVES.values()})), *each(distinct)],
    ]
    header = ["quantity", "paper", "this study (`paper`)", "`paper-ext`, five groups (first run)",
              "`paper-ext`, seven groups, label scaling",
              "`paper-ext`, seven groups, residual scaling (current preset)"]
    return table(header, rows)


def timings(lockfiles: Path = LOCKFILES) -> list[str]:
    paper = stage_seconds(lock("paper-full-study.lock", lockfiles))
    quick = stage_seconds(lock("quick-full-study.lock", lockfiles))
    order = ["generate", "ingest", "split", "train", "calibrate", "evaluate", "search", "freeze", "verify"]
    order += sorted(set(paper) - set(order))
    rows = []
    for s in order:
        try:
            t = metrics("paper-metrics", s, lockfiles).get("timing", {}).get("seconds")
        except FileNotFoundError:
            t = None
        rows.append([f"`{s}`", sec(paper[s]) if s in paper else DASH,
                     DASH if t is None else sec(t), sec(quick[s]) if s in quick else DASH])
    tp, tq = sum(paper.values()), sum(quick.values())
    rows.append(["all stages", f"{n(tp)} ({hms(tp)})", DASH, f"{n(tq)} ({hms(tq)})"])
    header = ["stage", "`paper-full-study.lock`, started to finished [s]",
              "`paper-metrics/<stage>.json`, `timing.seconds`", "`quick-full-study.lock`, started to finished [s]"]
    return table(header, rows)


def external(lockfiles: Path = LOCKFILES) -> list[str]:
    labels = {"paper": "this study (`paper`)", "five": "five groups", "seven": "seven groups, label scaling",
              "ext": "seven groups, residual scaling (current preset)",
              "weighted": "current preset, search by `weighted_joint`"}
    methods = [("global_joint_95", "global joint 95%"), ("support_mondrian_95", "support-Mondrian 95%"),
               ("support_normalised_95", "support-normalised 95%"), ("weighted_joint_95", "weighted joint 95%"),
               ("global_joint_90", "global joint 90%"), ("raw_95", "raw 95%")]
    rows = []
    for k, folder in EXTERNAL.items():
        v = metrics(folder, "verify", lockfiles)
        cert = metrics(folder, "search", lockfiles)["certificate"]["method"]
        total = v["n_runs"]
        jc = v["joint_coverage"]
        b = v["bounds_ok"]
        rows.append([labels[k], f"`{cert}`", f"{v['hard_feasible_runs']}/{total}",
                     f"{b['drag']}, {b['bending']}, {b['directional']}",
                     *[runs(jc[m], total) if m in jc else DASH for m, _ in methods],
                     f"{f(v['nrmse_mean'], 4)} / {f(v['nrmse_median'], 4)}"])
    header = ["study", "search certificate", "hard-feasible runs", "bounds met (drag, bending, directional)",
              *[f"joint coverage, {label}" for _, label in methods], "external NRMSE mean / median"]
    return table(header, rows)


# ----------------------------------------------------------------------------- pipeline.md

def stages(definitions=None) -> list[str]:
    from wingopt.pipeline.definitions import load_definitions

    d = definitions if definitions is not None else load_definitions()

    def out(o) -> str:
        s = f"`{o.name}`"
        notes = []
        if o.seal != "open":
            notes.append(o.seal if not o.unseal else f"{o.seal}, unseal {o.unseal}")
        if o.optional:
            notes.append("optional")
        return s + (f" ({'; '.join(notes)})" if notes else "")

    rows = []
    for s in d.stages:
        reads = ", ".join(f"`{i}`" for i in s.inputs) or DASH
        if s.external_source:
            reads += f"; or the folder named by `{s.external_source}`"
        labels = ", ".join(s.reads_labels) or DASH
        if s.unseals:
            labels += "; unseals " + ", ".join(f"`{u}`" for u in s.unseals)
        rows.append([f"`{s.name}`", f"`{s.function}`", reads, labels, ", ".join(out(o) for o in s.outputs)])
    return table(["stage", "function", "reads", "labels read", "writes (seal other than open)"], rows)


# ----------------------------------------------------------------------------- blocks

def generators(lockfiles: Path = LOCKFILES) -> dict[Path, dict[str, callable]]:
    return {
        PAPER_SCALE: {"comparison": lambda: comparison(lockfiles), "timings": lambda: timings(lockfiles),
                      "external": lambda: external(lockfiles), "fresh-seed": lambda: fresh.fresh_seed(lockfiles)},
        PIPELINE: {"stages": stages},
        SEARCH: {"acquisition-rounds": lambda: fresh.acquisition_rounds(lockfiles),
                 "acquisition-comparison": lambda: fresh.acquisition_comparison(lockfiles)},
    }


def blocks(text: str) -> list[tuple[str, int, int]]:
    """``(name, first, end)`` line indices of each generated block's body."""
    lines = text.split("\n")
    found, open_ = [], None
    for i, line in enumerate(lines):
        m = BEGIN.match(line.strip())
        if m:
            if open_ is not None:
                raise ValueError(f"line {i + 1}: generated block '{m['name']}' opens inside '{open_[0]}'")
            open_ = (m["name"], i + 1)
        elif line.strip() == END:
            if open_ is None:
                raise ValueError(f"line {i + 1}: '{END}' without a block")
            found.append((open_[0], open_[1], i))
            open_ = None
    if open_ is not None:
        raise ValueError(f"generated block '{open_[0]}' is not closed")
    return found


def render(text: str, gens: dict[str, callable]) -> str:
    """The text with every generated block's body replaced by what its generator writes."""
    lines = text.split("\n")
    for name, first, end in reversed(blocks(text)):
        if name not in gens:
            raise ValueError(f"unknown generated block '{name}'")
        lines[first:end] = gens[name]()
    return "\n".join(lines)


def check_text(text: str, gens: dict[str, callable], label: str = "") -> str | None:
    """None when every block equals its generator's output (and every generator has a
    block), else a message naming the first differing table and line."""
    lines = text.split("\n")
    try:
        present = blocks(text)
    except ValueError as exc:
        return f"{label}: {exc}"
    names = {b[0] for b in present}
    for name in gens:
        if name not in names:
            return f"{label}: generated block '{name}' missing"
    for name, first, end in present:
        if name not in gens:
            return f"{label}: unknown generated block '{name}'"
        want, have = gens[name](), lines[first:end]
        for j in range(max(len(want), len(have))):
            w = want[j] if j < len(want) else "<nothing>"
            h = have[j] if j < len(have) else "<nothing>"
            if w != h:
                return (f"{label}:{first + j + 1}: table '{name}' differs from the committed data\n"
                        f"  doc:       {h}\n  generated: {w}")
    return None


#: The committed studies whose summaries are regenerated from their committed lock and
#: metrics (``wingopt.report.study.Study.committed``): (lock, metrics folder, preset label,
#: summary). Their earlier summaries, rendered from the artifacts by the code of their day
#: (with its numbering of the paper's items), are kept beside as ``summary-rendered.md``.
COMMITTED_SUMMARIES = (
    ("lockfiles/paper-full-study.lock", "lockfiles/paper-metrics", "paper", "lockfiles/paper-report/summary.md"),
    *((f"lockfiles/{d}/wingopt.lock", f"lockfiles/{d}/metrics", label, f"lockfiles/{d}/summary.md")
      for d, label in (("paper-ext", "paper-ext"), ("paper-opt", "paper-opt"),
                       ("paper-ext-five", "paper-ext (the earlier five-group configuration)"),
                       ("paper-ext-seven", "paper-ext (the earlier seven-group configuration)"),
                       ("paper-ext-weighted-search", "paper-ext with search.method = weighted_joint"),
                       *((f"seed-{fresh.SEED}/{p}", f"{p}, seed {fresh.SEED}") for p in fresh.committed(LOCKFILES)))),
)


#: The studies whose report page is committed too (the faithful study and the current
#: siblings; about 450 KB each).
PAGES = ("lockfiles/paper-report/summary.md", "lockfiles/paper-ext/summary.md", "lockfiles/paper-opt/summary.md")


def committed_summary(lock: str, metrics: str, preset: str) -> str:
    """The summary of a committed study, regenerated from its lock and metrics."""
    from wingopt.report.render import build, to_markdown

    return to_markdown(build(committed_study(lock, metrics, preset)))


def committed_study(lock: str, metrics: str, preset: str):
    """A committed study (``Study.committed``), with the artifact tables committed in an
    ``artifacts/`` folder beside its lock where there is one."""
    from wingopt.report.study import Study

    root = (ROOT / lock).parent
    return Study.committed(ROOT / lock, ROOT / metrics, preset, f"{preset} ({lock}, {metrics}/)",
                           artifact_root=root if (root / "artifacts").is_dir() else None)


def write_pages() -> None:
    """Each committed study's report page (``index.html`` beside its ``summary.md``): the
    figures its metrics give, at paper scale. Not checked byte for byte (the PNGs and the
    package versions depend on the machine that draws them)."""
    from wingopt.report.render import build, to_html

    for lock, metrics, preset, out in COMMITTED_SUMMARIES:
        if out not in PAGES:
            continue
        study = committed_study(lock, metrics, preset)
        path = (ROOT / out).with_name("index.html")
        path.write_text(to_html(build(study)))
        print(f"wrote {path.relative_to(ROOT)}")


def check_summaries(write: bool) -> str | None:
    """Rewrite (``write``) or check every committed summary; the first that differs, or None."""
    for lock, metrics, preset, out in COMMITTED_SUMMARIES:
        text = committed_summary(lock, metrics, preset)
        path = ROOT / out
        if path.exists() and path.read_text() == text:
            continue
        if not write:
            return f"{out} differs from its regeneration from {lock} and {metrics}/ (python bench/paper_scale_doc.py --write)"
        path.write_text(text)
        print(f"rewrote {out}")
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="rewrite the generated blocks in the docs")
    g.add_argument("--check", action="store_true", help="exit 1 if a generated block differs")
    g.add_argument("--pages", action="store_true", help="write the committed studies' report pages (figures)")
    args = ap.parse_args(argv)
    if args.pages:
        write_pages()
        return 0
    for path, gens in generators().items():
        text = path.read_text()
        label = str(path.relative_to(ROOT))
        if args.check:
            msg = check_text(text, gens, label)
            if msg:
                print(msg, file=sys.stderr)
                return 1
        elif args.write:
            new = render(text, gens)
            if new != text:
                path.write_text(new)
                print(f"rewrote {label}")
        else:
            for name, gen in gens.items():
                print(f"## {label} {name}\n")
                print("\n".join(gen()) + "\n")
    if args.check or args.write:
        msg = check_summaries(args.write)
        if msg:
            print(msg, file=sys.stderr)
            return 1
    if args.check:
        print("generated tables agree with the committed data")
    return 0


if __name__ == "__main__":
    sys.exit(main())
