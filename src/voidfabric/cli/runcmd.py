"""``voidfabric run`` and ``voidfabric resume`` (``export-vtk`` lives in ``cli/vtkcmd.py``).

``voidfabric run`` with no options runs the study's headline case (Dr62, CSR 0.25, 4,000
particles, 10 post-liquefaction cycles) into a new folder under ``runs/``. Ctrl-C writes a
checkpoint and exits with status 130 (SIGTERM: 143, SIGHUP: 129); ``voidfabric resume RUN``
continues it. A run that fails (an unphysical state, a record that cannot be computed) prints one
line and exits with status 2, its status "failed".
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from ..config import CASES, QUICK, RunConfig
from ..errors import ConfigError
from ._settings import parse_settings, set_option

__all__ = ["run", "resume"]

_D = RunConfig()  # the defaults shown in --help, from the configuration model itself


def _shown(value: Any, quick_key: str) -> str:
    """``--help``'s default text: the default case's value, and the quick case's if it differs."""
    q = QUICK.get(quick_key, value)
    return f"{value:g}" if q == value else f"{value:g}; {q:g} with --quick"


def _summary(run: Any) -> str:
    st = run.status
    prep = run.preparation or {}
    liq = run.liquefaction
    lines = [f"run folder      {run.path}",
             f"status          {st.get('state')} ({st.get('reason')})"]
    if prep:
        lines.append(f"e_max / e_min   {prep.get('e_max', math.nan):.4f} / "
                     f"{prep.get('e_min', math.nan):.4f}")
        lines.append(f"prep friction   {prep.get('prep_friction', math.nan):.4f}  (e = "
                     f"{prep.get('e_prepared', math.nan):.4f}, target "
                     f"{prep.get('e_target', math.nan):.4f}, after re-equilibration "
                     f"{prep.get('e_final', math.nan):.4f})")
    if liq is not None:
        lines.append(f"liquefaction    during cycle {liq['cycle']} (gamma "
                     f"{100 * liq['gamma']:+.3f} %)")
    else:
        lines.append("liquefaction    not reached")
    lines.append(f"records         {len(run.series)}   snapshots {len(run.snapshots)}   "
                 f"wall {st.get('wall_elapsed', math.nan):.0f} s")
    threads = st.get("engine_threads") or {}
    total = sum(threads.values())
    if total:
        shares = ", ".join(f"{k} thread{'' if k == '1' else 's'} {100 * v / total:.0f} %"
                           for k, v in threads.items())
        lines.append(f"engine threads  {shares} of the shear steps")
    return "\n".join(lines)


def _interrupted(exc: Any) -> None:
    """Say how to continue; exit with 128 + the signal number (130, 143, 129)."""
    where = exc.path
    what = f"interrupted ({exc.signal_name})"
    if exc.checkpoint:
        click.echo(f"voidfabric: {what}; checkpoint written. Continue with: "
                   f"voidfabric resume {where}", err=True)
    else:
        click.echo(f"voidfabric: {what} during preparation (cached steps are kept). "
                   f"Continue with: voidfabric resume {where}", err=True)
    raise click.exceptions.Exit(exc.exit_code)


@click.command("run")
@click.option("--config", "config_file", type=click.Path(dir_okay=False, path_type=Path),
              help="TOML configuration file (sections material, sample, test, records, "
                   "numerics).")
@click.option("--sample", type=click.Choice(list(CASES)), show_default=_D.sample.name,
              help="Study sample preset (nominal relative density).")
@click.option("--csr", type=float, help="Cyclic stress ratio tau_cyc / sigma'_v0.",
              show_default=("the sample's middle CSR: " + ", ".join(
                  f"{k} {v[1]:g}" for k, v in CASES.items())))
@click.option("--particles", type=int, help="Number of particles.",
              show_default=_shown(_D.sample.n_particles, "sample.n_particles"))
@click.option("--post-cycles", type=int, help="Cycles after initial liquefaction.",
              show_default=_shown(_D.test.post_cycles, "test.post_cycles"))
@click.option("--seed", type=int, help="Seed of the random cloud.",
              show_default=_shown(_D.sample.seed, "sample.seed"))
@click.option("--checkpoint-every", type=float, metavar="SECONDS",
              help="Wall-clock seconds between checkpoints.",
              show_default=f"{_D.checkpoint_every:g}")
@click.option("--rate-factor", type=float, help="Multiply the default shear rate (e.g. 0.5).",
              show_default=_shown(_D.test.rate_factor, "test.rate_factor"))
@click.option("--quick", is_flag=True,
              help="The default case in miniature (800 disks, sheared twice as fast): "
                   "liquefaction, then cyclic mobility, in about two minutes.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Run folder (default: a new folder under runs/ named after the case).")
@click.option("--no-progress", is_flag=True, help="No progress display.")
@click.option("--protocol", type=click.Choice(["voidfabric", "published"]), default=None,
              help="Named parameter set: the package's defaults (voidfabric), or the one "
                   "calibrated to the published sample state and resistance (published).")
@set_option
def run(config_file: Path | None, sample: str | None, csr: float | None,
        particles: int | None, post_cycles: int | None, seed: int | None,
        checkpoint_every: float | None, rate_factor: float | None, quick: bool,
        out: Path | None, no_progress: bool, protocol: str | None,
        settings: tuple[str, ...]) -> None:
    """Run an undrained cyclic simple shear test (default: Dr62, CSR 0.25, 4000 particles)."""
    from ..config import RunConfig
    from ..protocols.runner import RunInterrupted, default_out, run_test

    flags = {"csr": csr, "particles": particles, "post_cycles": post_cycles, "seed": seed,
             "checkpoint_every": checkpoint_every, "rate_factor": rate_factor}
    flags = {k: v for k, v in flags.items() if v is not None}
    flags.update(parse_settings(settings))
    if config_file is not None:
        if quick:
            raise ConfigError("--quick cannot be combined with --config (use preset = "
                              "\"quick\" in the file)")
        cfg = RunConfig.from_toml(config_file, **({"protocol": protocol} if protocol else {}))
        if sample is not None:
            raise ConfigError("--sample cannot be combined with --config (set preset in the "
                              "file)")
        cfg = cfg.with_overrides(**flags)
    else:
        cfg = RunConfig.from_preset(sample=sample, quick=quick,
                                    **({"protocol": protocol} if protocol else {}), **flags)
    path = out if out is not None else default_out(cfg)
    proto = "" if cfg.protocol == "voidfabric" else f" (protocol {cfg.protocol})"
    click.echo(f"voidfabric: {cfg.case_name}{proto}: {cfg.sample.n_particles} particles, "
               f"{cfg.target_text}, CSR {cfg.test.csr:g}, "
               f"{cfg.test.post_cycles} post-liquefaction cycles, "
               f"shear rate {cfg.shear_rate:.4g} /s (I = {cfg.inertial_number_v0:.1e} at "
               f"{cfg.test.sigma_v0 / 1e3:g} kPa) -> {path}", err=True)
    try:
        result = run_test(cfg, path, progress=not no_progress)
    except RunInterrupted as exc:
        _interrupted(exc)
        return
    click.echo(_summary(result))


@click.command("resume")
@click.argument("run_dir", metavar="RUN", type=click.Path(file_okay=False, path_type=Path))
@click.option("--no-progress", is_flag=True, help="No progress display.")
def resume(run_dir: Path, no_progress: bool) -> None:
    """Continue a stopped or killed run from its last checkpoint."""
    from ..protocols.runner import RunInterrupted, run_test
    from ..store import load_run

    try:
        status = load_run(run_dir, check_snapshots=False).status
    except Exception:  # noqa: BLE001 - a damaged folder is still resumable from its checkpoint
        status = {}
    if status.get("state") == "finished":
        click.echo(f"voidfabric: {run_dir} is already finished ({status.get('reason')})",
                   err=True)
        return
    click.echo(f"voidfabric: resuming {run_dir}", err=True)
    try:
        result = run_test(out=run_dir, resume=True, progress=not no_progress)
    except RunInterrupted as exc:
        _interrupted(exc)
        return
    click.echo(_summary(result))
