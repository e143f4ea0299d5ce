"""``wingopt run``, ``wingopt status`` and ``wingopt lock check``: argument parsing and
display only; the runner (wingopt.pipeline) does the work. The runner is imported inside
the commands, so ``wingopt --help`` does not load it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from wingopt.cli.render import error_line, shown
from wingopt.errors import PipelineError, StageFailed, command, new_study_command

if TYPE_CHECKING:
    from wingopt.pipeline.status import StatusReport

err = Console(stderr=True)
out = Console()

#: Taken as text (an empty ``-w ""`` is refused, not read as the current folder) and made
#: absolute by :func:`_ws`, so a relative workspace behaves like an absolute one.
WORKSPACE = typer.Option("workspace", "--workspace", "-w", help="Study folder (created if needed).")
REPORT_LINES = 20

lock_app = typer.Typer(add_completion=False, no_args_is_help=True, help="Lockfile commands.")
study_app = typer.Typer(add_completion=False, no_args_is_help=True, help="Study (lineage) commands.")


def _ws(workspace: str) -> Path:
    """The workspace the user named, absolute (``store.workspace_path``); an empty path is a
    one-line error."""
    from wingopt.pipeline.store import workspace_path

    try:
        return workspace_path(workspace)
    except PipelineError as exc:
        _fail(exc)


def _fail(exc: PipelineError):
    error_line(exc, err)
    if isinstance(exc, StageFailed) and len(exc.report) > 1:
        for line in exc.report[:REPORT_LINES]:
            err.print(f"  {shown(line)}", highlight=False, soft_wrap=True)
        if len(exc.report) > REPORT_LINES:
            err.print(f"  ... and {len(exc.report) - REPORT_LINES} more")
    raise typer.Exit(exc.exit_code)


class _Bars:
    """Rich progress bars driven by the runner's ``progress(task, done, total)`` callback."""

    def __init__(self):
        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TimeElapsedColumn(), TimeRemainingColumn(), console=err, transient=True)
        self.tasks: dict[str, int] = {}

    def __call__(self, task: str, done: int, total: int):
        if task not in self.tasks:
            self.tasks[task] = self.bar.add_task(shown(task), total=total)
        self.bar.update(self.tasks[task], completed=done, total=total)

    def __enter__(self):
        self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        return self.bar.__exit__(*exc)


def register(app: typer.Typer) -> None:
    app.command("run")(run_cmd)
    app.command("status")(status_cmd)
    app.command("report")(report_cmd)
    app.add_typer(lock_app, name="lock")
    app.add_typer(study_app, name="study")


@study_app.command("new")
def study_new_cmd(
    workspace: str = typer.Argument(..., help="An empty or new folder for the study."),
    preset: str = typer.Option(None, "--preset", "-p", help="smoke | quick | paper, or a .toml file (default: the parent's, else quick)."),
    set_: list[str] = typer.Option(None, "--set", help="Override a parameter: section.key=value (repeatable)."),
    parent: Path = typer.Option(None, "--from", help="The study this one follows (its settings are the defaults)."),
):
    """Start a new study: a new lineage in a fresh workspace, which needs its own test
    evaluation, freeze and verification."""
    from wingopt.pipeline.study import start_study

    workspace = _ws(workspace)
    try:
        record = start_study(workspace, preset, set_ or [], parent)
    except PipelineError as exc:
        _fail(exc)
    lineage = record["lineage"]
    src = f" from {lineage['parent']['workspace']}" if lineage["parent"] else ""
    out.print(shown(f"new study {lineage['id']} in {workspace}{src} (preset {record['preset']}"
                    + (f", {' '.join(record['overrides'])}" if record["overrides"] else "") + ")"), highlight=False,
              soft_wrap=True)
    out.print(shown(f"run it with: {command('run all', workspace)}"), highlight=False, soft_wrap=True)


@study_app.command("preset")
def study_preset_cmd(
    preset: str = typer.Argument(..., help="The study's preset file at its new place (.toml)."),
    workspace: str = WORKSPACE,
):
    """Record where the study's preset file is now, after it was moved or renamed (the
    recorded overrides and lineage are kept; `wingopt status` then says whether its
    settings still match the lock)."""
    from wingopt.pipeline.study import record_preset_place

    workspace = _ws(workspace)
    try:
        record = record_preset_place(workspace, preset)
    except PipelineError as exc:
        _fail(exc)
    out.print(shown(f"study in {workspace}: preset file {record['preset']}"), highlight=False, soft_wrap=True)


def run_cmd(
    stage: str = typer.Argument(..., help="Stage name, or 'all' for every stage in order."),
    workspace: str = WORKSPACE,
    preset: str = typer.Option(None, "--preset", "-p", help="smoke | quick | paper, or a .toml file (default: the study's, else quick)."),
    set_: list[str] = typer.Option(None, "--set", help="Override a parameter: section.key=value (repeatable)."),
    input_: list[str] = typer.Option(None, "--input", help="Hand a stage input by path: name=PATH (seals still apply)."),
    force: bool = typer.Option(False, "--force", help="Run the stage even if it is up to date (not its upstream)."),
    no_deps: bool = typer.Option(False, "--no-deps", help="Do not bring the upstream up to date: refuse a missing "
                                                          "or stale input instead."),
    until: str = typer.Option(None, "--until", help="With 'all': stop after this stage."),
):
    """Run one stage after bringing its upstream up to date (or all stages, skipping those
    that are up to date)."""
    from wingopt.pipeline.runner import Runner

    workspace = _ws(workspace)
    try:
        with _Bars() as bars:
            runner = Runner(workspace, preset=preset, overrides=set_ or None, progress=bars,
                            log=lambda m: err.print(shown(m), highlight=False))
            if stage == "all":
                if input_:
                    raise PipelineError("--input applies to a single stage, not 'all'")
                results = runner.run_all(until=until)
            else:
                if until:
                    hint = command(f"run all --until {until}", workspace)
                    raise PipelineError(f"--until applies to 'all' (`{hint}`)")
                handed = {}
                for item in input_ or []:
                    if "=" not in item:
                        raise PipelineError(f"--input {item}: expected name=PATH")
                    k, v = item.split("=", 1)
                    handed[k] = Path(v).expanduser()
                results = runner.make(stage, handed, force=force, deps=not no_deps)
    except PipelineError as exc:
        _fail(exc)
    except KeyboardInterrupt:
        err.print("[bold red]interrupted:[/] nothing was recorded; finished chunks are kept and a rerun resumes")
        raise typer.Exit(130) from None
    for r in results:
        out.print(f"[bold]{shown(r.stage)}[/]: {shown(r.message)}", highlight=False)
    if results and not any(r.ran for r in results):
        out.print("everything is up to date")


def status_cmd(workspace: str = WORKSPACE,
               as_json: bool = typer.Option(False, "--json", help="Print lock state and all metrics as JSON.")):
    """Table of stages: done / stale / missing / tampered, short hashes and seals."""
    from wingopt.pipeline.runner import Runner

    workspace = _ws(workspace)
    try:
        report = Runner(workspace).status(metrics=as_json)
    except PipelineError as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(report.as_json(), indent=2, sort_keys=True))
    else:
        _print_status(report)


def _print_status(report: StatusReport) -> None:
    colour = {"done": "green", "stale": "yellow", "missing": "dim", "unrecorded": "yellow", "tampered": "bold red"}
    # the heading is a line of its own, not the table's title: a long path is wrapped, never cut
    out.print(shown(f"wingopt study in {report.workspace} (preset {report.preset})"), highlight=False, soft_wrap=True)
    t = Table()
    for c in ("stage", "state", "params", "outputs (content hash)", "seals", "note"):
        t.add_column(c)
    for r in report.stages:
        seals = sorted({o.seal for o in r.outputs})
        outs = "\n".join(shown(f"{o.artifact.split('.', 1)[1]} {o.content_hash[:10]}") for o in r.outputs)
        t.add_row(shown(r.stage), f"[{colour[r.state]}]{r.state}[/]", shown((r.params_hash or "")[:10]), outs,
                  shown(", ".join(seals)), shown(r.reason))
    out.print(t)
    lines = [f"sealed labels {', '.join(e['unsealed'])} read by {e['stage']} at {e['at']} (with "
             + ", ".join(f"{a} {h[:10]}" for a, h in e["after"].items()) + ")" for e in report.unsealed]
    lines += [f"stages upstream of {v} are frozen in this study (it has read sealed test labels)"
              for v in report.frozen_by]
    lines += [f"stages upstream of {v} are frozen in this study (it has frozen the designs)"
              for v in report.sealed_by["frozen"]]
    lines += [f"{v} and every stage upstream of it are frozen in this study (it has written external results); "
              f"a new study starts with `{new_study_command(report.workspace)}`"
              for v in report.sealed_by["external_results"]]
    lines += _acquisition_lines(report)
    lineage = report.lineage
    if lineage:
        parent = lineage.get("parent")
        lines.append(f"lineage {lineage.get('id')} (created {lineage.get('created')}"
                     + (f", follows {parent.get('workspace')}" if parent else "") + ")")
    for line in lines:
        out.print(shown(line), highlight=False, soft_wrap=True)
    if report.lock_problem:
        err.print(f"[bold red]warning:[/] {shown(report.lock_problem)}", highlight=False, soft_wrap=True)
    if report.ledger_problem:
        err.print(f"[bold red]warning:[/] {shown(report.ledger_problem)}", highlight=False, soft_wrap=True)


def _acquisition_lines(report: StatusReport) -> list[str]:
    """An acquisition study's rounds (``search.rounds``, ``search.acquired``), one line."""
    outs = {o.artifact: o for r in report.stages for o in r.outputs}
    if "search.rounds" not in outs or "search.acquired" not in outs:
        return []
    import pyarrow.parquet as pq

    try:
        t = pq.read_table(Path(report.workspace) / outs["search.rounds"].path).to_pydict()
    except (OSError, ValueError):
        return []
    fronts = ", ".join(f"{'start' if k and r == 0 else r}: {f}"
                       for k, (r, f) in enumerate(zip(t["round"], t["front"])))
    return [f"acquisition in search: {max(t['round'])} rounds, {sum(t['acquired_cases'])} solver cases acquired "
            f"(search.acquired {outs['search.acquired'].content_hash[:10]}); front designs by round {fronts}"]


@lock_app.command("check")
def lock_check_cmd(workspace: str = WORKSPACE,
                   against: Path = typer.Option(None, "--against", help="Compare content hashes and seals with this "
                                                "lockfile, which must record every artifact of the workspace."),
                   partial: bool = typer.Option(False, "--partial", help="With --against: compare only the artifacts "
                                                "both locks record (and say which).")):
    """Re-hash every artifact against the lockfile (exit 1 naming each mismatch)."""
    from wingopt.pipeline import lockfile as lf
    from wingopt.pipeline.runner import Runner
    from wingopt.pipeline.state import StageStates

    workspace = _ws(workspace)
    try:
        against = against.expanduser() if against is not None else None
        if partial and against is None:
            raise PipelineError("--partial applies to --against only")
        runner = Runner(workspace)
        judge = StageStates(runner.workspace, runner.definitions, runner.preset)
        comparison = judge.compare(against, partial) if against is not None else None  # an unreadable REF: exit 2
        problems = judge.check() + (comparison.problems if comparison else [])
        n = len(lf.read(runner.workspace).outputs())
    except PipelineError as exc:
        _fail(exc)
    if problems:
        for p in problems:
            err.print(f"[bold red]lock check failed:[/] {shown(p)}", highlight=False, soft_wrap=True)
        raise typer.Exit(1)
    line = f"lock check passed: all {n} recorded artifact(s) match their hashes"
    if comparison and comparison.absent:
        line += (f"; compared {len(comparison.compared)} of them with {against} (--partial): "
                 f"{', '.join(comparison.compared)}; not compared (not recorded there): {', '.join(comparison.absent)}")
    elif comparison:
        line += f" and the content hashes and seals that {against} records for all {len(comparison.compared)}"
    out.print(shown(line), highlight=False, soft_wrap=True)


@lock_app.command("migrate")
def lock_migrate_cmd(workspace: str = WORKSPACE):
    """Rewrite an earlier wingopt's lock at the current lock schema (the old one is kept
    as wingopt.lock.v1); artifacts are not touched, and the stages' states do not change."""
    from wingopt.pipeline.migrate import migrate
    from wingopt.pipeline.runner import Runner

    workspace = _ws(workspace)
    try:
        runner = Runner(workspace)
        n, backup = migrate(runner.workspace, runner.definitions, runner.params, runner.check)
    except PipelineError as exc:
        _fail(exc)
    if backup is None:
        out.print(shown(f"{workspace / 'wingopt.lock'} is already at the current lock schema; nothing to do"),
                  highlight=False, soft_wrap=True)
        return
    out.print(shown(f"migrated {n} lock entries of {workspace} to the current schema; lock check passed; the "
                    f"earlier lock is kept as {backup}"), highlight=False, soft_wrap=True)


def report_cmd(workspace: str = WORKSPACE):
    """Write report/index.html (self-contained) and report/summary.md from the locked study."""
    from wingopt.report import write_report

    workspace = _ws(workspace)
    try:
        page, summary, rep = write_report(workspace)
    except PipelineError as exc:
        _fail(exc)
    missing = rep.study.missing
    if missing:
        err.print(f"[yellow]incomplete study:[/] stage(s) {shown(', '.join(missing))} have not run; "
                  f"{len(rep.unavailable)} table(s)/figure(s) are listed as missing", highlight=False, soft_wrap=True)
    broken = [k for k, why in rep.unavailable.items() if not why.startswith("needs stage")]
    if broken:
        err.print(f"[yellow]warning:[/] {len(broken)} item(s) could not be built, e.g. {shown(broken[0])}: "
                  f"{shown(rep.unavailable[broken[0]])}", highlight=False, soft_wrap=True)
    out.print(shown(f"report: {page} ({len(rep.tables)} tables, {rep.figure_count} figures) and {summary}"),
              highlight=False, soft_wrap=True)
