"""Input disturbances D_b(t) (leader joints) and D_a(t) (follower joints), Eqs. 8 and 16.

The two kinds that the paper's theorems distinguish (Section 5):

- vanishing, finite energy (assumption ii, Theorem 1): ``decay``, an exponentially decaying
  step a exp(-(t - start)/tau); ``pulse``, a for start <= t < start + width;
- persistent, bounded (assumption iii, Theorem 2): ``constant``; ``sine``,
  a sin(2 pi f (t - start) + phase); ``noise``, uniform in [-a, a] per joint, held for
  ``hold`` seconds (sample-and-hold, so band-limited to about 1/(2 hold)), seeded from
  ``disturbance.seed``.

Each term has a per-joint amplitude a [N m] (a scalar means all three joints) and starts at
``start`` [s]. An arm's disturbance is the sum of its terms; it is added to the commanded
torques and recorded in the trace (``dist_leader_1..3``, ``dist_follower_1..3``).

Example config::

    disturbance:
      seed: 7
      leader:
        - {kind: decay, amplitude: [3, 0, 0], start: 0.5, tau: 0.2}
      follower:
        - {kind: sine, amplitude: 0.5, frequency: 2.0}
"""

from __future__ import annotations

import enum
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field

from twoarm_mj.model.fields import NonNeg, Pos, StrictModel, Torque3

__all__ = ["DisturbanceConfig", "Kind", "kind_of", "disturbance_series", "VANISHING", "PERSISTENT"]


class _Term(StrictModel):
    amplitude: Torque3 = Field(description="per-joint amplitude [N m]")
    start: NonNeg = Field(0.0, description="start time [s]")


class Decay(_Term):
    kind: Literal["decay"]
    tau: Pos = Field(description="decay time constant [s]")


class Pulse(_Term):
    kind: Literal["pulse"]
    width: Pos = Field(description="pulse length [s]")


class Constant(_Term):
    kind: Literal["constant"]


class Sine(_Term):
    kind: Literal["sine"]
    frequency: Pos = Field(description="frequency [Hz]")
    phase: float = Field(0.0, description="phase [rad]")


class Noise(_Term):
    kind: Literal["noise"]
    hold: Pos = Field(0.01, description="sample-and-hold period [s]")


Term = Annotated[Union[Decay, Pulse, Constant, Sine, Noise], Field(discriminator="kind")]
VANISHING = frozenset({"decay", "pulse"})
PERSISTENT = frozenset({"constant", "sine", "noise"})


class DisturbanceConfig(StrictModel):
    seed: int = Field(0, ge=0, description="seed of the noise terms")
    leader: tuple[Term, ...] = Field((), description="terms of D_b(t) on the leader's joints (see disturbance.py)")
    follower: tuple[Term, ...] = Field((), description="terms of D_a(t) on the follower's joints")


class Kind(str, enum.Enum):
    """What the paper's assumptions make of a disturbance."""

    NONE = "none"
    FINITE_ENERGY = "finite_energy"  # assumption (ii): Theorem 1
    PERSISTENT = "persistent"  # assumption (iii): Theorem 2


def kind_of(cfg: DisturbanceConfig) -> Kind:
    """Persistent if any term is; finite energy if all are vanishing; none without terms."""
    kinds = {term.kind for term in (*cfg.leader, *cfg.follower)}
    if not kinds:
        return Kind.NONE
    return Kind.PERSISTENT if kinds & PERSISTENT else Kind.FINITE_ENERGY


def _term_series(term, times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = np.asarray(term.amplitude)
    s = times - term.start
    on = s >= 0
    if term.kind == "decay":
        shape = np.where(on, np.exp(-np.clip(s, 0, None) / term.tau), 0.0)
    elif term.kind == "pulse":
        shape = (on & (s < term.width)).astype(float)
    elif term.kind == "constant":
        shape = on.astype(float)
    elif term.kind == "sine":
        shape = np.where(on, np.sin(2 * np.pi * term.frequency * s + term.phase), 0.0)
    elif term.kind == "noise":
        slot = np.floor(np.clip(s, 0, None) / term.hold + 1e-9).astype(np.int64)
        draws = rng.uniform(-1.0, 1.0, size=(int(slot.max()) + 1, 3))
        return np.where(on[:, None], draws[slot] * a, 0.0)
    else:  # pragma: no cover - the config's discriminator admits no other kind
        raise ValueError(f"unknown disturbance kind {term.kind!r}")
    return shape[:, None] * a


def disturbance_series(cfg: DisturbanceConfig, arm: str, times: np.ndarray) -> np.ndarray:
    """D(t) (N, 3) [N m] of ``arm`` ('leader' or 'follower') at ``times`` (N,) [s].

    Deterministic: the noise of term i of an arm comes from its own stream,
    ``SeedSequence([seed, arm, i])``, so adding a term never changes another's draws.
    """
    terms = getattr(cfg, arm)
    out = np.zeros((len(times), 3))
    arm_id = ("leader", "follower").index(arm)
    for i, term in enumerate(terms):
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, arm_id, i]))
        out += _term_series(term, times, rng)
    return out
