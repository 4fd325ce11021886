"""The CLI's tables: a run's summary and the stability test, printed with rich."""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table
from rich.text import Text

__all__ = ["out", "print_summary", "print_constants", "print_stability"]

out = Console(highlight=False, width=None if sys.stdout.isatty() else 120)


def print_constants(k) -> None:
    table = Table(title="gains only (no simulation needed)", show_header=False, box=None, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    table.add_row("lambda_c, lambda_mc", f"{k.lambda_c:.4g}, {k.lambda_mc:.4g}  (min, max eig C = diag(K_db, K_df))")
    table.add_row("lambda_g", f"{k.lambda_g:.4g}  (min eig G = diag(K_pb, K_pf))")
    table.add_row("lambda_3", f"{k.lambda_3:.4g}  (max(2, lambda_mc))")
    table.add_row("Lambda_2", f"{k.Lambda_2:.4g}  (1/2 min(lambda_g, 1) lambda_c / lambda_3)")
    table.add_row("alpha_1, alpha_2", f"{k.alpha_1:.4g}, {k.alpha_2:.4g}  (1/2 min, max eig P, Eq. 29)")
    out.print(table)


def print_stability(s: dict) -> None:
    if s.get("applies") is False:
        out.print(Text(f"stability test: {s['reason']}"))
        return
    table = Table(title="the test, and what the physics did", show_header=False, box=None, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    table.add_row("lambda_2 (from the run)", f"{s['lambda_2']:.4g}  (max ||Q - Q(t,0,0)|| / (||X|| + ||Y||))")
    holds = "[green]holds[/]" if s["condition_holds"] else "[red]fails[/]"
    table.add_row("condition lambda_2 < Lambda_2", f"{holds}  ({s['lambda_2']:.4g} vs {s['Lambda_2']:.4g})")
    table.add_row("disturbance", Text(f"{s['disturbance']}  (||Q(t,0,0)||: energy {s['q0_energy']:.4g}, "
                                      f"max {s['q0_max']:.4g})"))
    table.add_row("theorem", f"{s['theorem']} ({'finite energy' if s['theorem'] == 1 else 'persistent, bounded'})")
    table.add_row("predicted", Text(s["predicted"]))
    if s["ultimate_bound"] is not None:
        table.add_row("ultimate bound on ||z||", f"{s['ultimate_bound']:.4g}")
    table.add_row("observed", s["observed"])
    table.add_row("||z||: start, end", f"{s['z_initial']:.4g}, {s['z_final']:.4g}")
    table.add_row("||z||: max, last 20 %", f"{s['z_tail_max']:.4g}")
    table.add_row("V: start, end", f"{s['V_initial']:.4g}, {s['V_final']:.4g}")
    agrees = {True: "[green]yes[/]", False: "[red]NO[/]", None: "nothing to check: no prediction"}
    table.add_row("theory and physics agree", agrees[s["agrees"]])
    out.print(table)


def _fmt(value, unit: str = "", digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}{unit}"
    return f"{value}{unit}"


def print_summary(s, target: Path) -> None:
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_column(style="bold")
    table.add_column()
    colour = {"converged": "green", "bounded": "yellow", "diverged": "red", "interrupted": "magenta"}[s.verdict]
    table.add_row("verdict", f"[{colour}]{s.verdict}[/]")
    table.add_row("reason", Text(s.reason))
    if s.diverged_at is not None:
        table.add_row("diverged at", _fmt(s.diverged_at, " s"))
    loop = f", {s.backend} loop" if s.backend else ""
    wall = _fmt(s.wall_time, " s", 3)
    table.add_row("steps", f"{s.steps} ({_fmt(s.simulated_time, ' s')} simulated, {wall} wall{loop})")
    table.add_row("law", s.law)
    table.add_row("max |F| / final |F|", f"{_fmt(s.max_force_norm, ' N')} / {_fmt(s.final_force_norm, ' N', 3)}")
    table.add_row("settling time, force", _fmt(s.settling_time_force, " s"))
    table.add_row("settling time, position", _fmt(s.settling_time_position, " s"))
    table.add_row("max tracking error", _fmt(s.max_tracking_error * 1e3, " mm"))
    if s.saturated_steps:
        table.add_row("torque saturation", f"{s.saturated_steps} of {s.steps} steps")
    if s.model_mismatch:
        table.add_row("model error", Text(", ".join(f"{k} {v['plant']} (plant) vs {v['controller']} (controllers)"
                                                    for k, v in s.model_mismatch.items())))
    table.add_row("run folder", Text(str(target)))
    out.print(table)
