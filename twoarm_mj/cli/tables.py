"""The CLI's tables: a run's summary and the stability test, printed with rich."""

from __future__ import annotations

import math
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


_AGREES = {True: "[green]yes[/]", False: "[red]NO[/]", None: "nothing to check: no prediction"}


def _table(title: str) -> Table:
    table = Table(title=title, show_header=False, box=None, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    return table


def _num(value: float | None) -> str:
    """A constant; None (JSON's infinity) or inf: unbounded."""
    return "unbounded" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _lam(value: float | None, kind: str, samples: int = 0, valid: float = 1.0) -> str:
    if value is None or not math.isfinite(value):
        return (f"unbounded  (over {samples} sampled states, {valid:.0%} of them reachable: where a law's torque "
                "blows up, Q has no bound)")
    if kind == "linear":
        return f"{value:.4g}  (the region is the origin: the linearisation's ratio as z -> 0)"
    if kind == "lower bound":
        return f">= {value:.4g}  (the linearisation's ratio as z -> 0: already too large, no sampling needed)"
    return f"{value:.4g}  (sampled sup over {samples} states, {valid:.0%} of them reachable, then local maximisation)"


def print_stability(s: dict) -> None:
    """The stability report of :mod:`twoarm_mj.analysis.stability`: both certificates, and the run."""
    if s.get("applies") is False:
        out.print(Text(f"stability: {s['reason']}"))
        return
    p, c = s["paper"], s["sdp"]
    t = _table("the paper's test (Eq. 19, Theorems 1 and 2), over the region its argument keeps the motion in")
    t.add_row("region", Text(p["region"]))
    t.add_row("lambda_2, SI", Text(_lam(p["lambda_2"], p["kind"], p["samples"], p["valid"])))
    holds = lambda h: "[green]holds[/]" if h else "[red]fails[/]"  # noqa: E731
    t.add_row("condition, SI", f"{holds(p['holds'])}  (lambda_2 {_num(p['lambda_2'])} vs Lambda_2 {p['threshold']:.4g})")
    t.add_row("best units", Text(f"time in {p['time_unit']:.3g} s, force in {p['force_unit']:.3g} N: lambda_2 "
                                 f"{'>= ' if p['best_kind'] == 'lower bound' else ''}{_num(p['best_lambda_2'])} vs "
                                 f"Lambda_2 {p['best_threshold']:.4g}"))
    t.add_row("condition, best units", holds(p["best_holds"]))
    if p["no_units_bound"] >= 1:
        t.add_row("no units certify", Text(f"lambda_2 / Lambda_2 >= {p['no_units_bound']:.3g} under every choice of "
                                           "units (the X-block's spectral radius)"))
    t.add_row("predicted", Text(p["predicted"]))
    t.add_row("observed", s["observed"])
    t.add_row("theory and physics agree", _AGREES[p["agrees"]])
    along = s.get("along_run")
    if along:
        t.add_row("along this run", Text(f"ratio up to {along['lambda_2_along_run']:.4g}: a lower bound on lambda_2, "
                                         "a diagnostic, never a certificate"))
    out.print(t)
    t = _table("the semidefinite certificate (V = z^T P z for the linearisation along the desired motion)")
    if c["certified"]:
        forced = "; with the forcing Q(t,0,0): see the region" if c["q_max"] else ""
        t.add_row("local stability",
                  f"[green]proven[/] for z' = M(t) z: exponential, decay rate {c['decay_rate']:.4g} 1/s{forced}")
    else:
        t.add_row("local stability", Text(f"not proven ({c['status']})"))
    t.add_row("how", Text(f"LMIs at {c['samples']} times (margin {c['margin'] or 0:.3g}); gaps between them "
                          f"within {c['eps']:.3g}; remainder's linear part {c['L1']:.3g} ||z|| (balanced norms)"))
    if c["level"] is not None:
        t.add_row("region", Text(f"V <= {c['level']:.4g} is invariant (remainder <= {c['L1']:.3g} ||z|| + "
                                 f"{c['L']:.3g} ||z||^2 up to ||z|| = {c['rho']:.3g}); ultimately "
                                 f"V <= {c['ultimate_level']:.4g}"))
    elif c["certified"]:
        t.add_row("region", Text(f"no invariant level set: the forcing ||Q(t,0,0)|| up to {c['q_max']:.4g} pushes "
                                 "too hard for the remainder bound"))
    if c["initial_level"] is not None:
        t.add_row("initial error", f"V(z0) = {c['initial_level']:.4g} "
                                   f"({'inside' if c['holds_initial'] else 'not inside'} the certified region)")
    t.add_row("predicted", Text(c["predicted"]))
    if c["max_level"] is not None:
        t.add_row("observed", f"{s['observed']}; V up to {c['max_level']:.4g} along the run")
    t.add_row("theory and physics agree", _AGREES[c["agrees"]])
    out.print(t)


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
