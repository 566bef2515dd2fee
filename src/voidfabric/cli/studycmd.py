"""``voidfabric study``: the study's cases on Dask, then the report across cases."""

from __future__ import annotations

import click

from .sweepcmd import case_options, case_overrides, echo_outcome, result_printer

#: samples per case unless --seeds says otherwise: N_L scatters by factors between samples,
#: so every case needs several to carry an interval
STUDY_SEEDS = 5


@click.command("study")
@case_options(seeds=STUDY_SEEDS)
@click.option("--quick", is_flag=True,
              help="Small, fast cases (the --quick run settings): a demonstration.")
@click.option("--reference", type=click.Path(dir_okay=False), default=None,
              metavar="FILE.toml", help="Published values per case or density, shown next to "
                                        "the measured ones with their ratio.")
@click.option("--particles", type=click.IntRange(10, 10_000_000), default=None,
              help="Particles per sample (default: the preset's).")
@click.option("--post-cycles", type=click.IntRange(0, 10_000), default=None,
              help="Stop after this many post-liquefaction cycles.")
@click.option("--report-only", is_flag=True,
              help="Run nothing: write the report from the case folders already in --out.")
@click.option("--no-progress", is_flag=True, help="No live table (one line per case).")
@click.option("--out", type=click.Path(file_okay=False), required=True,
              help="Study folder: one folder per case and seed, the report in OUT/report.")
def study(cases: tuple[str, ...], seeds: int, workers: int | None, scheduler: str | None,
          protocol: str, settings: tuple[str, ...], quick: bool, reference: str | None,
          particles: int | None, post_cycles: int | None, report_only: bool,
          no_progress: bool, out: str) -> None:
    """Run the study (resuming a stopped one), then write OUT/report/study.md."""
    from ..study import read_reference, run_study, write_study_report
    from ..sweep import parse_cases

    ref = read_reference(reference) if reference is not None else None
    if report_only:
        rep = write_study_report(out, reference=ref)
        click.echo(f"study: report of {len(rep.tables['cases'])} run(s): {rep.markdown}")
        return
    selected = parse_cases(list(cases) or None, seeds=seeds)
    overrides = case_overrides(particles, post_cycles, quick, protocol, settings, selected)
    click.echo(f"study: {len(selected)} run(s) into {out}"
               + (f" on {scheduler}" if scheduler else ""))
    res = run_study(selected, out, workers=workers, scheduler=scheduler,
                    overrides=overrides,
                    reference=ref,
                    progress=not no_progress, on_result=result_printer(no_progress))
    echo_outcome("study", res.sweep)
    if res.report is not None:
        click.echo(f"  report: {res.report.markdown}")
    else:
        click.echo(f"  no report: {res.report_error}", err=True)
    if res.sweep.failed:
        raise click.exceptions.Exit(1)
