"""`twoarm-mj run`, `figures` and `analyze`: one config, the paper's four, the stability test."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from twoarm_mj.cli.app import LazyProgress, app, guard, say
from twoarm_mj.cli.tables import out, print_constants, print_stability, print_summary
from twoarm_mj.errors import ConfigError

@app.command()
def run(
    config: Path = typer.Argument(..., help=(
        "YAML config, e.g. configs/fig3_critical.yaml, or a built-in name: fig3_critical (see `twoarm-mj list`)")),
    out_dir: Optional[Path] = typer.Option(None, "--out", help=(
        "run folder [default: runs/<config stem>/, or runs/<config stem>-<hash of the --set overrides>/]")),
    sets: Optional[List[str]] = typer.Option(None, "--set", metavar="KEY=VALUE", help="override a key: --set follower.law=decoupled (repeatable; YAML values)"),
    no_recording: bool = typer.Option(False, "--no-recording", help="skip recording.rrd"),
    no_certificates: bool = typer.Option(False, "--no-certificates", help=(
        "skip the stability certificates (0.3-2 s; summary.json then says they were not computed)")),
    plot: bool = typer.Option(False, "--plot", help="also write plot.png (the paper's figure layout)"),
    force: bool = typer.Option(False, "--force", help="replace an existing run folder"),
) -> None:
    """Simulate one config and write its run folder (Ctrl-C stops it and keeps what ran)."""

    def body() -> None:
        from twoarm_mj.io.rundir import RunFolder, run_folder
        from twoarm_mj.io.safety import Interrupts
        from twoarm_mj.loop import Simulation
        from twoarm_mj.io.bundled import resolve
        from twoarm_mj.model.loading import load_config

        path = resolve(config, "configs", "CONFIG", say)
        cfg = load_config(path, sets or [])
        target = out_dir if out_dir is not None else run_folder(Path("runs"), path, sets or [])
        sim = Simulation(cfg)
        with Interrupts(say, "stopping the run and saving the steps done") as interrupts, \
                RunFolder(target, force=force, recording=not no_recording, plot=plot, steps=sim.steps, say=say,
                          certificates=not no_certificates, title=" ".join([path.stem, *(sets or [])])) as folder:
            bar = LazyProgress(f"simulating {config.name}")  # the folder is checked and locked: now simulate
            try:
                result = sim.run(progress=bar, writer=folder.trace_writer(cfg), stop_requested=lambda: interrupts.requested)
            finally:
                bar.close()
            summary = folder.finish(result)
        print_summary(summary, target)
        if result.interrupted or interrupts.requested:
            what = f"the {summary.steps} steps done are" if result.interrupted else "the finished run is"
            typer.echo(f"interrupted: {what} saved in {target}", err=True)
            raise typer.Exit(130)

    guard(body)


@app.command()
def figures(
    out_dir: Path = typer.Option(Path("figures"), "--out", help="where the PNGs go"),
    runs_dir: Path = typer.Option(Path("runs"), "--runs", help="run folders to reuse or write"),
    configs_dir: Optional[Path] = typer.Option(None, "--configs", help=(
        "folder holding the paper's fig*.yaml [default: each found by its name, as run NAME finds it]")),
    sets: Optional[List[str]] = typer.Option(None, "--set", metavar="KEY=VALUE", help=(
        "override a key of all four configs, e.g. a law of your own (repeatable)")),
    force: bool = typer.Option(False, "--force", help="replace run folders that hold other runs"),
) -> None:
    """Write fig2.png ... fig5.png (the paper's Figs. 2-5) and compare.png, running what is missing."""

    def body() -> None:
        from twoarm_mj.io.figures import PAPER_FIGURES, compare_figure, run_figure, save
        from twoarm_mj.io.ownership import check_overwritable, write_marker
        from twoarm_mj.io.rundir import reusable, run_folder, run_or_reuse
        from twoarm_mj.io.safety import Interrupts, locked
        from twoarm_mj.model.loading import load_config

        from twoarm_mj.io.bundled import bundled, resolve

        if configs_dir is None:  # each found by its name, as `run NAME` finds it: the user's copy first
            paths = {key: resolve(Path(stem), "configs", "CONFIG") for key, (stem, _) in PAPER_FIGURES.items()}
        else:
            paths = {key: configs_dir / f"{stem}.yaml" for key, (stem, _) in PAPER_FIGURES.items()}
        missing = [f"--configs: '{p}' does not exist" for p in paths.values() if not p.is_file()]
        if missing:
            raise ConfigError(missing)
        for key, path in paths.items():
            if configs_dir is None and not path.resolve().is_relative_to(bundled("configs").resolve()):
                say(f"{key}: {path}")
        names = [f"{key}.png" for key in PAPER_FIGURES] + ["compare.png"]
        configs = {key: load_config(paths[key], sets or []) for key in PAPER_FIGURES}  # all checked first
        check_overwritable(out_dir, "figures", names)  # before any simulation
        for key in PAPER_FIGURES:  # every run folder too: a refusal after a figure was drawn would be too late
            reusable(configs[key], run_folder(runs_dir, paths[key], sets or []), force=force)
        with Interrupts(say, "saving the run under way, then stopping") as interrupts, locked(out_dir):
            out_dir.mkdir(parents=True, exist_ok=True)
            write_marker(out_dir, "figures", names)
            panels = []
            for key, (stem, title) in PAPER_FIGURES.items():
                stored, reused = run_or_reuse(configs[key], run_folder(runs_dir, paths[key], sets or []), force=force,
                                              stop_requested=lambda: interrupts.requested)
                if interrupts.requested:
                    typer.echo(f"interrupted: {stored.path} saved; the figures were not all drawn", err=True)
                    raise typer.Exit(130)
                save(run_figure(stored.trace, stored.summary, stored.config, title), out_dir / f"{key}.png")
                panels.append((title, stored.trace, stored.summary))
                out.print(f"{key}.png  {stem}: {stored.summary.verdict} "
                          f"({'reused' if reused else 'simulated'} {stored.path})", markup=False, highlight=False)
            save(compare_figure(panels), out_dir / "compare.png")
        out.print(f"compare.png; figures in {out_dir}/", markup=False)

    guard(body)


@app.command()
def analyze(
    target: Path = typer.Argument(..., help="a config (.yaml) or a run folder"),
    runs_dir: Path = typer.Option(Path("runs"), "--runs", help="where a config's run is reused or written"),
    sets: Optional[List[str]] = typer.Option(None, "--set", metavar="KEY=VALUE", help="override a key of the config (repeatable)"),
    force: bool = typer.Option(False, "--force", help="replace a run folder that holds another run"),
) -> None:
    """The stability certificates of a run's config (the paper's test, sound; a semidefinite one)
    and whether the physics kept them."""

    def body() -> None:
        from twoarm_mj.analysis.evaluate import NOT_ASKED, evaluate
        from twoarm_mj.analysis.lyapunov import gain_constants
        from twoarm_mj.laws import builtin_laws
        from twoarm_mj.io.rundir import read_run, run_folder, run_or_reuse
        from twoarm_mj.loop.divergence import Divergence
        from twoarm_mj.loop.result import RunResult
        from twoarm_mj.model.loading import load_config

        from twoarm_mj.io.bundled import resolve

        if target.is_dir():
            if sets:
                raise ConfigError([f"--set: a run folder's config is the one it ran ('{target}'); give a config "
                                   "file or name to analyze it with overrides"])
            stored = read_run(target)
        else:
            path = resolve(target, "configs", "TARGET", say)
            cfg = load_config(path, sets or [])
            # the constants of the test, from the gains alone, before any simulation
            print_constants(gain_constants([*cfg.leader.kd, *cfg.follower.kd], [*cfg.leader.kp, *cfg.follower.kp]))
            if not builtin_laws(cfg):
                out.print("(C and G are the config's kp and kd whatever the law: for a law of your own they only split "
                          "the error system, X'' + C X' + G X = Q, and Q, measured on the physics, carries the rest)",
                          markup=False, highlight=False)
            stored, reused = run_or_reuse(cfg, run_folder(runs_dir, path, sets or []), force=force)
            out.print(f"run: {'reused' if reused else 'simulated'} {stored.path}", markup=False, highlight=False)
        stab, summ = stored.summary.stability, stored.summary
        # a run made --no-certificates (or by an older version): its config's certificates now,
        # checked against its trace (they come from the config alone; the run is not repeated)
        if not stab or stab.get("reason") == f"not applied: {NOT_ASKED}" or \
                "paper" not in stab and stab.get("applies") is not False:
            stopped = Divergence(summ.diverged_at, summ.steps - 1, summ.reason) if summ.verdict == "diverged" else None
            stab = evaluate(RunResult(stored.config, stored.trace, stopped, summ.wall_time,
                                      interrupted=summ.verdict == "interrupted")).stability
        print_summary(stored.summary, stored.path)
        print_stability(stab)

    guard(body)
