"""
Stage 6: ensemble
=================

- :func:`stage_ensemble`: samples -> colour -> consensus for the photo as given and, where the
  consensus found a rival basin of T (:data:`ENSEMBLE_RIVAL`) and the sky is not one the acceptance
  stage will refuse as grey (:func:`.checks.will_be_grey`), for :data:`ENSEMBLE_SIZE` - 1
  perturbed sample sets (half of them in a second process where a core is free: :mod:`.members`); the
  median member goes on.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .checks import check_clear_fraction, will_be_grey
from .consensus import sample_blocks, stage_colour, stage_consensus
from .members import run_members
from .samples import stage_samples
from .state import ENSEMBLE_SIZE, Run

__all__ = ["ENSEMBLE_RIVAL", "ENSEMBLE_SIZE", "stage_ensemble"]


ENSEMBLE_RIVAL = 0.5
"""The other members run when member 0's consensus search found a second basin of T holding at
least this fraction of the best one's first-pass count (``RansacResult.rival``, reported as
``ensemble_rival``; below :data:`core.estimation.fit.CANDIDATE_FRACTION`, so whenever a second basin
is refined), or did not search the T grid exhaustively. With one basin there is nothing for
a perturbed sample set to flip to: its members differ only by the continuous change the fit's own
sigma covers. Measured: bpy's sunrise has rival 0.27-0.38 in every member and view, and all five
members move T by at most 0.0042 (0.17 sigma) and sigma by at most 3.2 %; the SKIPP'D photo
(0.84-0.96), UCEEB (0.73) and the equirectangular sunset (0.92-1.0) run all five. Skipping them makes
an estimate of a sky with one answer five times cheaper in its consensus."""


def stage_ensemble(run: Run) -> Run:
    """Member 0 (the photo as given) decides refusals; the median of the members that
    give an estimate goes on, with all their T (see :data:`ENSEMBLE_SIZE`); a sky whose
    consensus has one basin keeps member 0 alone (:data:`ENSEMBLE_RIVAL`)."""
    members = [_run_member(run, 0)]
    if _needs_ensemble(members[0]):  # a perturbed member may find no estimate (None)
        run = replace(run, basins=_basins(members[0]))
        members += [m for m in run_members(run, range(1, ENSEMBLE_SIZE), _run_member) if m is not None]
    Ts = np.array([_member_turbidity(m) for m in members])
    chosen = members[int(np.argsort(Ts, kind="stable")[(len(Ts) - 1) // 2])]  # the median member reports
    ensemble = tuple(float(t) for t in Ts)
    chosen = _with_uncertainty(chosen)
    assert chosen.consensus is not None and members[0].consensus is not None  # _run_member ran stage_consensus
    R = replace(chosen.consensus, rival=members[0].consensus.rival)  # the rival that ran the ensemble
    return replace(chosen, member=0, warnings=members[0].warnings, ensemble=ensemble, consensus=R)


def _basins(m0: Run) -> tuple[float, ...]:
    """T of the grid rows where member 0's consensus search started its refinements (the best of each
    basin of T it refined, ``RansacResult.candidates``): members 1-4 start their consensus there
    (``Run.basins``, ``fit.ransac(start_rows=...)``) instead of searching the T grid again.

    Each member still draws its own samples (the lattice turned, the sun moved one pixel), takes each
    start's own densest window, refines it and keeps the candidate that then holds the most samples, so
    it still jumps between the basins; it now also refines the basins its own search would have left
    below ``fit.CANDIDATE_FRACTION`` (on the sunset, members 2 and 3 then keep T 2.37, a basin with more
    support than the one they chose alone). Measured against each member's own search: T moved 0.0000
    (SKIPP'D), 0.0054 (UCEEB, 0.007 sigma) and 0.0057 (sunset, 0.024 sigma); sigma 0.073, 0.726 -> 0.764,
    0.235 -> 0.233; a member's consensus costs 40-60 % less (the first pass over the grid was most of it)."""
    R = m0.consensus
    assert R is not None and R.tables is not None  # _run_member ran stage_consensus
    return tuple(float(R.tables["grid"][c[0]]) for c in R.candidates)


def _member_turbidity(m: Run) -> float:
    """T of a member's consensus fit (:func:`check_clear_fraction` refuses a member without one)."""
    assert m.consensus is not None and m.consensus.fit is not None
    return m.consensus.fit.turbidity


def _run_member(run: Run, member: int) -> Run:
    """Samples -> colour -> consensus -> clear-sky check of one ensemble member."""
    m = replace(run, member=member)
    m = stage_samples(m)
    m = stage_colour(m)
    m = stage_consensus(m)
    check_clear_fraction(m)
    return m


def _needs_ensemble(m0: Run) -> bool:
    """Whether the perturbed members must run (:data:`ENSEMBLE_RIVAL`; NaN, a search that was not
    exhaustive, runs them; a second refined basin has a rival of at least ``fit.CANDIDATE_FRACTION``).
    Not for a sky the acceptance stage will refuse as grey whichever member reports
    (:func:`.checks.will_be_grey`): member 0 goes on alone and is refused there, with the same words."""
    assert m0.consensus is not None  # _run_member ran stage_consensus
    return not m0.consensus.rival < ENSEMBLE_RIVAL and not will_be_grey(m0)


def _with_uncertainty(m: Run) -> Run:
    """The reporting member with its final fit's full sigma (every member is fitted without it, so a refused
    sky never pays for it): not for a sky the acceptance stage refuses as grey (:func:`.checks.will_be_grey`),
    whose refusal needs none."""
    if m.member == 0 and will_be_grey(m):
        return m
    from .fit import complete_uncertainty

    l, th, ga, az, _ = m.used()
    assert m.consensus is not None  # _run_member ran stage_consensus
    R = complete_uncertainty(m.consensus, l, th, ga, *m.t_range, blocks=sample_blocks(th, az, m.sun_azimuth))
    return replace(m, consensus=R)
