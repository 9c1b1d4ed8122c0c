"""Trial moves: the one place a run-time design gets what it measures.

A design may use only what a robot integrator has: the commands it sends and the
tracker's trace of trial moves on the robot, noise included, and what is identified from
that trace. :class:`TrialMoves` is that interface. Each trial move is a co-simulation of
one command on the scenario's plant (the same closed loop, CAN drives included where the
scenario has them), measured by the scenario's tracker with a noise seed of its own:
never the scored run's seed, never a trial's twin. A :class:`TrialMove` hands out the
measured TCP, the commanded TCP (the forward kinematics of the joint command sent) and
the command's end pose; the true TCP and the plant object stay inside this module.

Every design counts the trial moves it used (``trial_moves`` in each variant's metrics);
the unshaped trial move, which identification and the settle designs share, is made once
per set-up.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from cosim.experiment.resolved import Setup
    from zts_fmu.shaping.shaper import Shaper

__all__ = ["TrialMove", "TrialMoves", "trial_seed", "trials_of", "TRIAL_SEED_TAG"]

TRIAL_SEED_TAG = 0x54524941  # "TRIA": the trial moves' stream of seeds, apart from the scored run
UNSHAPED = "unshaped"


def trial_seed(scored_seed: int, k: int) -> int:
    """The tracker seed of trial move k (0, 1, ...) of a run scored with ``scored_seed``.

    Drawn from numpy's SeedSequence over (scored seed, tag, k): independent streams, and a
    value equal to the scored seed (chance 2^-32) is stepped past.
    """
    k_seq = int(k)
    while True:
        seed = int(np.random.SeedSequence([int(scored_seed), TRIAL_SEED_TAG, k_seq])
                   .generate_state(1)[0])  # fmt: skip
        if seed != int(scored_seed):
            return seed
        k_seq += 1 << 20  # pragma: no cover - a 2^-32 event


@dataclass(frozen=True)
class TrialMove:
    """One measured trial move: what the tracker saw and what was commanded.

    index : int, its place among the set-up's trial moves (0 the unshaped one)
    label : str, what it was for ("unshaped", "settle polish 1", ...)
    seed : int, its tracker noise seed (differs from the scored run's and every other's)
    command : dict, the command: {"kind": "unshaped"} or {"kind": "shaped", "shaper": ...}
    t : (N,) times [s]; p_meas : (N, 3) measured TCP [m]; p_cmd : (N, 3) commanded TCP [m]
    q_end : (nq,) the command's end pose [rad]; move_end_s : the command's end [s]
    settle_s : float or None, its settle into 1 mm on the measured trace [s]
    """

    index: int
    label: str
    seed: int
    command: dict
    t: np.ndarray = field(repr=False)
    p_meas: np.ndarray = field(repr=False)
    p_cmd: np.ndarray = field(repr=False)
    q_end: np.ndarray = field(repr=False)
    move_end_s: float
    settle_s: float | None

    def summary(self) -> dict[str, Any]:
        """JSON-ready: index, label, seed, command, move end and measured settle."""
        return {"index": self.index, "label": self.label, "seed": self.seed,
                "command": self.command, "move_end_s": self.move_end_s,
                "settle_s": self.settle_s}  # fmt: skip


class TrialMoves:
    """The trial moves of one set-up, made on demand and kept (``setup.cache.trials``)."""

    def __init__(self, setup: Setup) -> None:
        self._setup = setup
        self.moves: list[TrialMove] = []

    @property
    def scored_seed(self) -> int:
        """The tracker seed of the scored runs, which no trial move uses."""
        return int(self._setup.settings.tracker.seed)

    def unshaped(self) -> TrialMove:
        """The unshaped trial move (the planned profile itself), made once a set-up."""
        for m in self.moves:
            if m.command["kind"] == UNSHAPED:
                return m
        return self._move(UNSHAPED, UNSHAPED, None)

    def shaped(self, shaper: Shaper, label: str) -> TrialMove:
        """A new trial move of conventional shaping of the programmed move by ``shaper``
        (it holds the limits; with no headroom, t_acc = 0, it is the variant's command)."""
        return self._move(label, "delayed", shaper)

    def _move(self, label: str, variant: str, shaper: Shaper | None) -> TrialMove:
        from cosim.experiment.wiring import run_variant

        s = self._setup
        k = len(self.moves)
        seed = trial_seed(self.scored_seed, k)
        taken = {m.seed for m in self.moves}
        while seed in taken:  # pragma: no cover - distinct streams collide at 2^-32
            k += 1
            seed = trial_seed(self.scored_seed, k)
        tracker = dataclasses.replace(s.settings.tracker, seed=seed)
        trial_setup = dataclasses.replace(
            s, settings=dataclasses.replace(s.settings, tracker=tracker),
            shaper=s.shaper if shaper is None else shaper,
        )  # fmt: skip
        run = run_variant(trial_setup, variant)
        try:
            command: dict = {"kind": UNSHAPED} if shaper is None else {
                "kind": "shaped", "shaper": shaper.to_dict()}  # fmt: skip
            move = TrialMove(
                index=len(self.moves),
                label=label,
                seed=seed,
                command=command,
                t=run.t.copy(),
                p_meas=run.p_meas.copy(),
                p_cmd=run.p_cmd.copy(),
                q_end=run.q_cmd[-1].copy(),
                move_end_s=float(run.metrics["move_end_s"]),
                settle_s=run.metrics["settle_s"],
            )
        finally:
            run.trace.remove()
        self.moves.append(move)
        return move

    def summary(self) -> list[dict[str, Any]]:
        """Every trial move made so far (TrialMove.summary), in order."""
        return [m.summary() for m in self.moves]


def trials_of(setup: Setup) -> TrialMoves:
    """The set-up's trial moves (made on first use, shared by its copies)."""
    if setup.cache.trials is None:
        setup.cache.trials = TrialMoves(setup)
    return setup.cache.trials
