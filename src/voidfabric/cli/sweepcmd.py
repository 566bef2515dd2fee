"""``voidfabric sweep``: many cases on Dask distributed (default: the nine of Table 1).

Exit status: 0 when every case finished (or was already finished), 1 when a case failed (the
others still ran), 2 for a user error (bad --cases, dask missing, unreachable scheduler),
130 when interrupted (the unfinished cases resume on the next sweep over the same --out).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import click

from ._settings import parse_settings, set_option

if TYPE_CHECKING:
    from ..sweep import CaseResult

__all__ = ["sweep", "case_options", "case_overrides", "echo_outcome", "result_printer"]


def case_options(command: Callable | None = None, *, seeds: int = 1) -> Callable:
    """The case-selection options shared by ``sweep`` and ``study``: --cases, --seeds (default
    ``seeds``), --workers, --scheduler, --protocol, --set. Use as ``@case_options`` or
    ``@case_options(seeds=5)``."""
    if command is None:
        return lambda c: case_options(c, seeds=seeds)
    from ..config import PROTOCOLS

    options = [
        click.option("--cases", "cases", multiple=True, metavar="SPEC",
                     help="Cases: 'Dr62:0.25', 'Dr46' (its three CSRs) or 'all'; comma-separated "
                          "or repeated. Default: the nine cases of Table 1."),
        click.option("--seeds", type=click.IntRange(1, 100), default=seeds, show_default=True,
                     help="Independently generated samples per case (seeds 1..N)."),
        click.option("--workers", type=click.IntRange(1, 512), default=None,
                     help="Local worker processes; default min(cases, cores). Each run's engine "
                          "gets max(1, cores // workers) threads."),
        click.option("--scheduler", metavar="ADDRESS", default=None,
                     help="Use an existing Dask scheduler (e.g. tcp://host:8786) instead of a "
                          "local cluster; the run folders must be on a shared file system."),
        click.option("--protocol", type=click.Choice(list(PROTOCOLS)), default="voidfabric",
                     show_default=True,
                     help="Named parameter set: the package's defaults, or the one calibrated "
                          "to the published sample state and resistance."),
    ]
    for option in reversed(options):
        command = option(command)
    return set_option(command)


def case_overrides(particles: int | None, post_cycles: int | None, quick: bool,
                   protocol: str = "voidfabric", settings: tuple[str, ...] = (),
                   cases: list | None = None) -> dict:
    """The run overrides that ``sweep`` and ``study`` take from their command-line options
    (``settings``: the ``--set`` texts, applied last), checked on the first of ``cases`` so
    that a wrong key or value stops the command before any case starts."""
    overrides: dict = {}
    if protocol != "voidfabric":
        overrides["protocol"] = protocol
    if particles is not None:
        overrides["particles"] = particles
    if post_cycles is not None:
        overrides["post_cycles"] = post_cycles
    if quick:
        overrides["quick"] = True
    overrides.update(parse_settings(settings))
    if cases:
        from ..sweep import case_config

        case_config(cases[0], overrides)  # raises ConfigError: one line, exit status 2
    return overrides


def result_printer(no_progress: bool) -> Callable[[CaseResult], None]:
    """A per-case callback: one line per finished case when there is no live table."""

    def line(r: CaseResult) -> None:
        if no_progress:
            click.echo(f"{r.case}: {r.state} ({r.action or '?'}) {r.reason} [{r.wall_s:.0f} s]")

    return line


def echo_outcome(command: str, res: Any) -> None:
    """Print a sweep result's state counts, wall-clock and failed cases (``res``: SweepResult)."""
    counts: dict[str, int] = {}
    for r in res.results:
        counts[r.state] = counts.get(r.state, 0) + 1
    click.echo(f"{command}: {', '.join(f'{v} {k}' for k, v in sorted(counts.items()))} in "
               f"{res.wall_s:.1f} s on {res.workers} worker(s)")
    for r in res.failed:
        click.echo(f"  failed: {r.case}: {r.reason}", err=True)


@click.command("sweep")
@case_options
@click.option("--out", type=click.Path(file_okay=False), default="runs/sweep",
              show_default=True, help="Folder of the case folders and the comparison.")
@click.option("--particles", type=click.IntRange(10, 10_000_000), default=None,
              help="Particles per sample (default: the preset's).")
@click.option("--post-cycles", type=click.IntRange(0, 10_000), default=None,
              help="Stop after this many post-liquefaction cycles.")
@click.option("--quick", is_flag=True, help="Small, fast cases (the --quick run settings).")
@click.option("--no-progress", is_flag=True, help="No live table (one line per case).")
@click.option("--no-compare", is_flag=True, help="Skip the final comparison.")
def sweep(cases: tuple[str, ...], seeds: int, workers: int | None, scheduler: str | None,
          protocol: str, settings: tuple[str, ...],
          out: str, particles: int | None, post_cycles: int | None, quick: bool,
          no_progress: bool, no_compare: bool) -> None:
    """Run a set of cases on Dask; resume unfinished ones, skip finished ones, then compare."""
    from ..sweep import parse_cases, run_sweep

    selected = parse_cases(list(cases) or None, seeds=seeds)
    overrides = case_overrides(particles, post_cycles, quick, protocol, settings, selected)
    click.echo(f"sweep: {len(selected)} case(s) into {out}"
               + (f" on {scheduler}" if scheduler else ""))
    res = run_sweep(selected, out, workers=workers, scheduler=scheduler,
                    overrides=overrides,
                    progress=not no_progress, compare=not no_compare,
                    on_result=result_printer(no_progress))
    echo_outcome("sweep", res)
    if res.comparison is not None:
        click.echo(f"  comparison: {res.comparison / 'comparison.md'}")
    elif res.comparison_error and not no_compare:
        click.echo(f"  no comparison: {res.comparison_error}", err=True)
    if res.failed:
        raise click.exceptions.Exit(1)
