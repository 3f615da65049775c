"""What a robust search holds before any of its units ran, in plain Python (no JAX).

A paced search (``deadline``, ``jifem place --budget``) that fits none of its units returns the
layout it starts from: the baseline (its worst ratio to its own entries on the same draws is 1),
else the greedy start, else the middle of the space's box. :func:`skipped_stages` names what it
then skipped, the same lines :func:`jifem.placement.search.place_robust` writes; a command
whose budget cannot even fit the import of JAX answers with it before importing JAX
(``jifem.cli.place``).
"""

from __future__ import annotations

__all__ = ["skipped_stages"]


def skipped_stages(n_iterations: int, rounds: int, polish_steps: int,
                   held: str = "baseline") -> list[str]:
    """The ``"skipped"`` lines of a robust search that ran nothing: every swarm iteration and
    the swarms' start, the polish's rounds (when it has any) and the decision.

    Args:
      n_iterations: the swarms' iterations. rounds: the corrected polish's rounds.
      polish_steps: its Adam steps per round (0: no polish, not named).
      held: what is returned instead ("baseline", "start").

    >>> skipped_stages(60, 4, 60)[0]
    "swarm iterations 1-60 of 60 (and the swarms' start)"
    """
    lines = [f"swarm iterations 1-{n_iterations} of {n_iterations} (and the swarms' start)"]
    if polish_steps > 0 and rounds > 0:
        lines.append(f"polish rounds 1-{rounds} of {rounds} (and its first measurement)")
    lines.append(f"the decision (no candidate but the {held})")
    return lines
