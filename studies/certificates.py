"""The stability certificates against the physics, over every point of every sweep in sweeps/.

    python studies/certificates.py [--out studies/results] [--fresh]

Runs each sweep with ``twoarm-mj sweep`` (resuming what an earlier study left), then reports,
per sweep and per certificate:

- **certifies**: the points it certifies, and that number as a fraction of the points the
  physics shows stable (not diverged). The paper's test certifies a point when its condition
  lambda_2 < Lambda_2 holds (in SI, or in the best units found); the semidefinite certificate
  proves the linearisation locally exponentially stable (``sdp_certified``), and its invariant
  level set holds the initial error (``sdp_holds_initial``).
- **false**: the points it made a prediction for that the run contradicts: a region that holds
  the initial error, left by the run (V above the certified level) or a diverging run; for the
  paper's test, a run that does not converge (Theorem 1) or ends outside its bound (Theorem 2).
- locally certified but diverged: no contradiction (local stability says nothing about a start
  outside the region), shown to say how far "local" reaches.

It writes ``certificates.md`` (the table) and ``certificates.png`` (per sweep: the verdicts over
the first two axes, with what each certificate certifies marked) into ``--out``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = sorted((ROOT / "sweeps").glob("*.yaml"))
COLOURS = {"converged": "#3a9e4f", "bounded": "#c9b037", "diverged": "#d1342f", "interrupted": "#999999"}


def run(sweep: Path, out: Path, fresh: bool) -> dict[str, np.ndarray]:
    target = out / sweep.stem
    done = (target / "results.parquet").exists() and not fresh
    if not done:
        flag = ["--force"] if target.exists() else []
        subprocess.run([sys.executable, "-m", "twoarm_mj", "sweep", str(sweep), "--out", str(target), *flag],
                       check=True, cwd=ROOT)
    table = pq.read_table(target / "results.parquet")
    return {name: np.asarray(table.column(name).to_pylist(), dtype=object) for name in table.column_names}


def _true(col: np.ndarray) -> np.ndarray:
    return np.array([v is True for v in col])


def _false(col: np.ndarray) -> np.ndarray:
    return np.array([v is False for v in col])


def certificates(rows: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """certificate -> (the points it certifies, its false certificates), as masks."""
    si = _true(rows["paper_holds"])
    best = si | _true(rows["paper_best_holds"])
    return {
        "paper, SI": (si, si & _false(rows["paper_agrees"])),
        "paper, best units": (best, best & _false(rows["paper_agrees"])),
        "SDP, local": (_true(rows["sdp_certified"]), np.zeros(len(si), bool)),
        "SDP, region holds z0": (_true(rows["sdp_holds_initial"]), _false(rows["sdp_agrees"])),
    }


def table(results: dict[str, dict[str, np.ndarray]]) -> str:
    lines = ["| sweep | points | stable | certificate | certifies | of the stable | false | "
             "locally certified, diverged |", "|---|---:|---:|---|---:|---:|---:|---:|"]
    for name, rows in results.items():
        stable = rows["verdict"] != "diverged"
        for i, (cert, (certified, false)) in enumerate(certificates(rows).items()):
            frac = (certified & stable).sum() / max(stable.sum(), 1)
            head = f"| `{name}` | {len(stable)} | {int(stable.sum())} |" if i == 0 else "| | | |"
            extra = str(int((certified & ~stable).sum())) if cert == "SDP, local" else ""
            lines.append(f"{head} {cert} | {int(certified.sum())} | {frac:.0%} | {int(false.sum())} | {extra} |")
    return "\n".join(lines) + "\n"


def _axes(rows: dict[str, np.ndarray], sweep: Path) -> tuple[str, str]:
    import yaml

    from twoarm_mj.sweep.spec import axis_column

    keys = [axis_column(k) for k in (yaml.safe_load(sweep.read_text()).get("grid") or {})]
    return keys[0], keys[1] if len(keys) > 1 else keys[0]


def figure(results: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    n = len(results)
    cols = 2
    fig = Figure(figsize=(12.0, 5.2 * ((n + 1) // cols)), dpi=100, layout="constrained")
    axes = fig.subplots((n + 1) // cols, cols, squeeze=False).ravel()
    for ax, (name, rows) in zip(axes, results.items()):
        kx, ky = _axes(rows, next(s for s in SWEEPS if s.stem == name))
        x, y = rows[kx].astype(float), rows[ky].astype(float)
        for verdict, colour in COLOURS.items():
            m = rows["verdict"] == verdict
            if m.any():
                ax.scatter(x[m], y[m], c=colour, s=42, marker="s", label=f"{verdict} ({int(m.sum())})")
        certs = certificates(rows)
        marks = [(certs["SDP, local"][0], dict(marker="s", s=42, facecolors="none", edgecolors="black",
                                               linewidths=0.8), "SDP: locally stable"),
                 (certs["SDP, region holds z0"][0], dict(marker="o", s=10, c="black"), "SDP: region holds z0"),
                 (certs["paper, best units"][0], dict(marker="x", s=30, c="#7b2fa8"), "paper's test holds")]
        for mask, style, label in marks:
            if mask.any():
                ax.scatter(x[mask], y[mask], label=f"{label} ({int(mask.sum())})", **style)
        false = np.logical_or.reduce([f for _, f in certs.values()])
        if false.any():
            ax.scatter(x[false], y[false], marker="*", s=120, c="magenta", label=f"FALSE certificate ({int(false.sum())})")
        ax.set_title(f"sweeps/{name}.yaml", loc="left")
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        ax.legend(fontsize=7, loc="upper right", framealpha=0.85)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle("Certificates against the physics: every point of every sweep", fontsize=12)
    fig.savefig(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "studies" / "results")
    parser.add_argument("--fresh", action="store_true", help="rerun the sweeps an earlier study left")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = {s.stem: run(s, args.out, args.fresh) for s in SWEEPS}
    text = table(results)
    (args.out / "certificates.md").write_text(text)
    figure(results, args.out / "certificates.png")
    print(text)
    print(f"written: {args.out / 'certificates.md'}, {args.out / 'certificates.png'}")


if __name__ == "__main__":
    main()
