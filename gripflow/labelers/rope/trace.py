"""A rope's centreline through its skeleton graph: crossings paired, overlaps walked twice (pure functions).

Each crossing is passed straight through by pairing its branches with the least bending (the
idea of mBEST); where the plain reading meets junctions of three branches, the stretches that
overlap are walked twice (:mod:`gripflow.labelers.rope.overlaps`); where it is ambiguous, the
last passing label may pick the pairing.
"""

from __future__ import annotations

import itertools
from typing import Callable, NamedTuple

import numpy as np

from gripflow.labelers.rope.overlaps import (nearest_reading, overlap_candidates, overlap_kind,
                                             overlap_sides, path_length, place_strands, through_crossings)
from gripflow.labelers.rope.skeleton import (Branch, SkeletonGraph, degrees, merge_close_junctions, merge_degree_two,
                                             port_direction, ports_at)
from gripflow.labelers.rope.touching import pick, touching_readings, trim_touching_ends

__all__ = ["trace_path", "trace_touching"]

_PAIRINGS = (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)))
_MAX_COMBINATIONS = 729  # 3 ** 6 crossings
_MERGE_WIDTHS = 3.0  # junctions closer than this many rope widths are one crossing
# where junctions merged that far make one of five branches or more (no reading pairs it), crossings lying
# close together are read apart again, merged only this close: a thick rope's loop puts its two crossings
# within three widths of each other
_MERGE_FALLBACK = (1.5, 1.0)
_MAX_TURN = 1.0  # 1 + cos of the outgoing directions: a strand turning more than 90 degrees in a crossing
_MAX_TURN_WIDE = 0.5  # ... or more than 60 degrees in a crossing merged from junctions spread wide:
_WIDE_CROSSING = 0.8  # reaching this many rope widths from its centre (a thick rope's closed loop)
_TOUCH_MARGIN = 0.5  # a reading of a touching end this close in bending to the best is a rival (1 + cos: 60 degrees)


def _walk(g: SkeletonGraph, start: int, partner: dict) -> tuple[list[tuple[int, int]], int]:
    """Follow branches from end node ``start``; at a crossing leave by the port paired with the arrival.

    Returns the walk as (branch, end it was entered by: 0 its start, 1 its finish) and the node it stopped at
    (-1 where it came back to a branch it had used).
    """
    node, used, seq = start, set(), []
    inc = g.incident(start)
    if not inc:
        return seq, start
    br_i = inc[0]
    end = 0 if g.branches[br_i].a == start else 1
    while True:
        if br_i in used:
            return seq, -1
        used.add(br_i)
        seq.append((br_i, end))
        br = g.branches[br_i]
        node = br.b if end == 0 else br.a
        arrival = (br_i, 1 - end)
        if node < 0 or node not in partner:
            return seq, node
        br_i, end = partner[node][arrival]


def trace_path(g: SkeletonGraph, *, width_px: float, start_rc: np.ndarray | None = None,
               section_px=None, prior_rc: np.ndarray | None = None,
               length_band: tuple[float, float] | None = None,
               regraph=None) -> tuple[np.ndarray, str]:
    """The rope's centreline through the graph as ordered (row, col) pixels, and a reason when it fails.

    Junctions closer than ``_MERGE_WIDTHS`` rope widths merge into one crossing; where that makes a
    junction of five branches or more, which no pairing reads, they are merged again only as close as
    each of ``_MERGE_FALLBACK`` widths (two crossings of a thick rope's loop lie that near). At every
    crossing the four branch ends are paired; of all pairings whose walk uses
    every branch once and runs end to end, the one that bends least is taken.

    Where that finds no path, junctions of three branches, in pairs joined by a branch, are read as
    two stretches of the rope touching side by side or crossing at a shallow angle: the joining
    branch is walked twice, once along each strand, each half a width to its side (a loop at such a
    junction, otherwise read as a P-shaped end, is then the rope's loop past a shallow crossing).
    ``section_px``, a callable giving the mask's local width (px, this graph's scale) at (K, 2)
    skeleton pixels, tells them apart: side by side the overlap is two widths wide throughout, a
    crossing narrows to about one in its middle. Where one stretch lies on the other (one width
    throughout) the mask does not show which strand leaves by which end: ``prior_rc``, the last passing
    label's nodes (N, 2) from the tip, this graph's (row, col), picks the reading that lies nearer
    them; without it, or where it does not clearly prefer one, the frame is flagged ambiguous.
    ``length_band``, the rope's (lowest, highest) length in this graph's px, rules out twice-walked
    readings that make the rope too long or too short. At a junction of four whose mask is two widths
    wide at its centre (``section_px``), strands touch rather than cross (:func:`touching_strands`). Without ``section_px`` such junctions are not
    resolved. ``regraph(keep_loops)`` gives the graph afresh (``g`` is changed by the plain reading),
    pruned with its loops kept or not (``prune_spurs(..., keep_loops=...)``: kept, a loop past a shallow
    crossing can be read); it is called only when the plain reading meets a junction of three, or one of
    five or more (the crossings read apart).
    """
    path, reason = _trace(g, width_px, start_rc, None, keep_loops=False, prior_rc=prior_rc, waist_px=section_px)
    if regraph is not None and reason.startswith("unresolvable crossing (a junction of") and \
            max(degrees(g).values(), default=0) >= 5:
        for merge in _MERGE_FALLBACK:
            apart = regraph(False)
            again, why = _trace(apart, width_px, start_rc, None, keep_loops=False, prior_rc=prior_rc,
                                waist_px=section_px, merge_widths=merge)
            if not why and not apart.loops_read_as_ends:
                # (a loop read as a P-shaped end is walked whichever way its pixels run; which way the rope
                # does, the T reading would say on the graph merged as far as ever: such a reading is not taken)
                g.loops_read_as_ends = 0  # the reading returned is this one, which reads no loop as an end
                return again, ""
    if reason != "unresolvable crossing (a junction of 3 branches)" or section_px is None or regraph is None:
        return path, reason
    for keep_loops in (False, True):
        again, why = _trace(regraph(keep_loops), width_px, start_rc, section_px, keep_loops=keep_loops, waist_px=section_px,
                            prior_rc=prior_rc, length_band=length_band)
        if not why:
            g.loops_read_as_ends = 0  # the reading returned is this one, whose loops are its own
            return again, ""
        if why.startswith("ambiguous overlap"):
            reason = why  # the frame shows an overlap that it cannot resolve: say so
    return path, reason


def _trace(g: SkeletonGraph, width_px: float, start_rc, section_px, *, keep_loops: bool,
           prior_rc: np.ndarray | None = None, length_band=None, waist_px=None,
           merge_widths: float = _MERGE_WIDTHS) -> tuple[np.ndarray, str]:
    """:func:`trace_path` on one reading of the graph: twice-walked stretches only with ``section_px``."""
    merge_close_junctions(g, max_gap_px=merge_widths * width_px)
    merge_degree_two(g, keep_loops=keep_loops)
    deg = degrees(g)
    ends = [n for n in range(len(g.node_rc)) if deg[n] == 1]
    odd = [n for n in range(len(g.node_rc)) if deg[n] >= 3 and deg[n] != 4]
    candidates: list[list[int]] = [[]]
    if odd:
        candidates = overlap_candidates(g, odd) if section_px is not None and all(deg[n] == 3 for n in odd) else []
        if not candidates:
            return np.empty((0, 2)), f"unresolvable crossing (a junction of {deg[odd[0]]} branches)"
    elif section_px is not None:
        return np.empty((0, 2)), "no junction to read as an overlap"
    if len(ends) != 2:
        if not ends:
            return np.empty((0, 2)), "no free rope end (the skeleton is a closed loop)"
        return np.empty((0, 2)), f"{len(ends)} rope ends in the skeleton, expected 2"
    if start_rc is not None:
        ends.sort(key=lambda n: float(np.hypot(*(g.node_rc[n] - start_rc))))
    else:
        ends.sort(key=lambda n: tuple(g.node_rc[n]))
    reach = max(3, int(round(width_px)))
    skip = 0.75 * width_px  # the crossing blob: a strand's direction is read where it leaves it
    kiss = touching_strands(g, width_px, waist_px, reach, skip) if waist_px is not None else {}
    readings = _readings(g, ends, candidates, width_px, section_px, length_band, reach, skip, kiss=kiss)
    if not readings:
        many = sum(d == 4 for d in deg.values())
        if 3 ** many > _MAX_COMBINATIONS:
            return np.empty((0, 2)), f"unresolvable crossing ({many} crossings in one rope)"
        return np.empty((0, 2)), "unresolvable crossing (no pairing runs the rope end to end)"
    readings.sort(key=lambda r: r.bending)
    if len(readings) > 1 and any(r.guessed for r in readings):
        # two stretches lie one on the other, and the mask does not show which way each runs on
        if prior_rc is None:
            return np.empty((0, 2)), "ambiguous overlap (two stretches of the rope lie on each other)"
        picked = nearest_reading([r.path for r in readings], prior_rc, width_px, farthest=False)
        if picked is None:
            return np.empty((0, 2)), "ambiguous overlap (two stretches of the rope lie on each other; the last " \
                                     "passing label fits both readings)"
        readings = [readings[picked]]
    best, best_turn, best_spread = readings[0].path, readings[0].turn, readings[0].spread
    if best_turn > (_MAX_TURN_WIDE if best_spread > _WIDE_CROSSING else _MAX_TURN):
        # the best pairing still turns a strand sharply inside the crossing: a shallow crossing or a
        # tight loop whose skeleton does not say which way the rope runs through it
        angle = np.degrees(np.arccos(np.clip(best_turn - 1.0, -1.0, 1.0)))
        reason = f"ambiguous crossing (a strand turns {180 - angle:.0f} degrees through it)"
        if prior_rc is None:
            return np.empty((0, 2)), reason
        # the last passing label, a few frames back, says which way the rope runs through
        every = _readings(g, ends, candidates, width_px, section_px, length_band, reach, skip, every=True, kiss=kiss)
        drawn = [r.drawn() for r in every]  # compared as drawn: through a wide crossing the skeleton's detour
        picked = nearest_reading(drawn, prior_rc, width_px)  # slips the nodes past it along the rope
        if picked is None:
            return np.empty((0, 2)), reason + "; the last passing label fits no one pairing"
        return drawn[picked], ""
    return best, ""


class _Reading(NamedTuple):
    """One walk through the graph."""

    path: np.ndarray  # (K, 2) row, col
    bending: float  # the sum over its crossings of 1 + cos between the paired ports' directions
    turn: float  # the sharpest of those
    spread: float  # the widest crossing's reach, rope widths
    guessed: bool  # whether it guesses which way strands lying one on the other run
    drawn: Callable[[], np.ndarray]  # the path drawn straight through its crossings (through_crossings)


def _readings(g: SkeletonGraph, ends: list[int], candidates: list[list[int]], width_px: float, section_px,
              length_band, reach: int, skip: float, every: bool = False, kiss=None) -> list[_Reading]:
    """The walks from end to end through the graph, each branch of a candidate set walked twice: the
    least-bending walk of each reading of the overlaps, or with ``every`` the walk of every pairing."""
    readings = []
    for twice in candidates:
        kinds = {i: overlap_kind(section_px(g.branches[i].pixels) / width_px) for i in twice}
        stacked = [i for i in twice if kinds[i] == "stacked"]
        for swaps in itertools.product((False, True), repeat=len(stacked)):
            swap = {i: kinds[i] == "crossing" for i in twice} | dict(zip(stacked, swaps))
            walked = SkeletonGraph(g.node_rc, list(g.branches), g.node_radius)
            doubled = {}
            for i in twice:
                walked.branches.append(Branch(g.branches[i].pixels, g.branches[i].a, g.branches[i].b))
                doubled[i] = doubled[len(walked.branches) - 1] = (i, swap[i])
            found = _best_walk(walked, ends, doubled, reach, skip, np.inf, every, kiss=kiss)
            wdeg = degrees(walked)
            reach_px = max([g.node_radius.get(n, 0.0) for n in wdeg if wdeg[n] == 4], default=0.0)
            spread = reach_px / max(width_px, 1e-9)
            for seq, sides, cost, turn in (found if every else [found] if found is not None else []):
                pieces = place_strands(walked, seq, sides, width_px, section_px)
                path = np.vstack(pieces)
                if twice and length_band is not None and not (0.9 * length_band[0] <= path_length(path)
                                                              <= 1.05 * length_band[1]):
                    continue  # walking this branch twice makes the rope too long or too short
                readings.append(_Reading(path, cost, turn, spread, bool(stacked),
                                         lambda w=walked, q=seq, p=pieces: through_crossings(w, q, p, width_px, reach)))
    return readings


def _best_walk(g: SkeletonGraph, ends: list[int], doubled: dict, reach: int, skip: float, bound: float,
               every: bool = False, kiss: dict | None = None):
    """The least-bending pairing of every crossing's ports whose walk runs end to end over every branch once.

    Returns (walk, sides of its twice-walked stretches, bending, the sharpest turn), or None when no
    pairing below ``bound`` does; with ``every``, the list of every pairing's that does.
    """
    deg = degrees(g)
    crossings = [n for n in range(len(g.node_rc)) if deg[n] == 4]
    if 3 ** len(crossings) > _MAX_COMBINATIONS:
        return [] if every else None
    ports = {}
    for n in crossings:
        ports[n] = ports_at(g, n)
    # each port's direction, read where the strand leaves the crossing, once for all pairings
    dirs = {n: [port_direction(g.branches[b], e, reach, g.node_rc[n], skip + g.node_radius.get(n, 0.0))
                for b, e in ports[n]] for n in crossings}
    best, found = None, []
    kiss = kiss or {}
    for choice in itertools.product(range(3), repeat=len(crossings)):
        if any(kiss.get(n) == k for n, k in zip(crossings, choice)):
            continue  # strands lying side by side at this junction touch there, they do not cross
        partner, cost, turn = {}, 0.0, 0.0
        for n, k in zip(crossings, choice):
            ps, table = ports[n], {}
            for i, j in _PAIRINGS[k]:
                bend = 1.0 + float(np.dot(dirs[n][i], dirs[n][j]))  # 0 when the rope runs straight through
                cost += bend
                turn = max(turn, bend)
                table[ps[i]], table[ps[j]] = ps[j], ps[i]
            partner[n] = table
        if cost >= bound and not every:
            continue
        seq, last = _walk(g, ends[0], partner)
        if last != ends[1] or len(seq) != len(g.branches):
            continue
        sides = overlap_sides(g, seq, doubled, reach, skip, 2.0 * reach) if doubled else {}
        if sides is None:
            continue
        best, bound = (seq, sides, cost, turn), cost
        found.append(best)
    return found if every else best


def trace_touching(regraph, *, width_px: float, start_rc: np.ndarray | None = None, prior_rc: np.ndarray | None = None,
                   length_band: tuple[float, float] | None = None,
                   waist_px=None) -> tuple[np.ndarray, str, tuple[bool, bool]]:
    """The centreline of a rope whose end (or both ends) touches another stretch of it, making a T.

    The reading for frames where :func:`trace_path` meets junctions of three and finds a free end too
    few: each such junction is read as an end butting against a stretch that runs straight through
    (:func:`~gripflow.labelers.rope.touching.touching_readings`). Of the readings that run end to end
    over every branch once, with a length in ``length_band`` (as in :func:`trace_path`), the one
    that bends least at its crossings and T's is taken; where a distinct reading bends within
    ``_TOUCH_MARGIN`` of it, the last passing label ``prior_rc`` picks one, and without it the frame
    is flagged ambiguous. A touching end is cut back half a width from the junction, to the edge of
    the stretch it touches.

    Parameters
    ----------
    regraph : callable(keep_loops) -> SkeletonGraph
        The pruned graph afresh; its loops are kept (a loop at a T is the rope's, not a P-shaped end).
    width_px, start_rc, prior_rc, length_band
        As in :func:`trace_path`, in the graph's px.
    waist_px : callable, optional
        The mask's width at (K, 2) graph pixels: junctions two widths wide are strands touching,
        not crossing (:func:`touching_strands`).

    Returns
    -------
    path : (K, 2) ndarray
        (row, col), empty when it fails.
    reason : str
        "" or why not.
    touching : (bool, bool)
        Whether the path's first and last ends touch the rope (they are not carried to the mask's edge).
    """
    fail = np.empty((0, 2)), "unresolvable crossing (a junction of 3 branches)", (False, False)
    g = regraph(True)
    merge_close_junctions(g, max_gap_px=_MERGE_WIDTHS * width_px)
    merge_degree_two(g, keep_loops=True)
    reach = max(3, int(round(width_px)))
    skip = 0.75 * width_px
    paths, costs, turns, cuts = [], [], [], []
    for reading in touching_readings(g, reach, skip):
        cut = reading.graph
        merge_degree_two(cut, keep_loops=True)
        kiss = touching_strands(cut, width_px, waist_px, reach, skip) if waist_px is not None else {}
        ends = list(reading.ends)
        if start_rc is not None:
            ends.sort(key=lambda n: float(np.hypot(*(cut.node_rc[n] - start_rc))))
        else:
            ends.sort(key=lambda n: tuple(cut.node_rc[n]))
        found = _best_walk(cut, ends, {}, reach, skip, np.inf, kiss=kiss)
        if found is None:
            continue
        seq, _, bending, turn = found
        path = np.vstack(place_strands(cut, seq, {}, width_px, None))
        if length_band is not None and not 0.9 * length_band[0] <= path_length(path) <= 1.05 * length_band[1]:
            continue
        paths.append(path)
        costs.append(bending + reading.tee)
        turns.append(max(turn, reading.tee_max))
        cuts.append((ends[0] in reading.touching, ends[1] in reading.touching))
    if not paths:
        return fail
    k, why = pick(paths, costs, _TOUCH_MARGIN, width_px, prior_rc)
    if k is None:
        return np.empty((0, 2)), why, (False, False)
    if turns[k] > _MAX_TURN:
        angle = np.degrees(np.arccos(np.clip(turns[k] - 1.0, -1.0, 1.0)))
        return np.empty((0, 2)), f"ambiguous end (the rope turns {180 - angle:.0f} degrees where an end touches it)", \
            (False, False)
    path, touching = trim_touching_ends(paths[k], cuts[k], width_px)
    return path, "", touching


_KISS_WAIST = 1.7  # a junction this many rope widths wide at its centre is two strands touching side by side


def touching_strands(g: SkeletonGraph, width_px: float, waist_px, reach: int, skip: float) -> dict[int, int]:
    """Crossings of ``g`` that are two strands touching side by side, each with the pairing they rule out.

    Where two stretches of the rope cross, the mask at the crossing's centre is about one width
    across (a little more at a steep angle); where they only touch, side by side, it is two. There
    the strands bounce off each other: each pairs two ports next to each other around the junction,
    and the pairing that joins opposite ports (a crossing) is ruled out; the least bending of the other
    two is then read as usual. ``waist_px`` gives the mask's width at (K, 2) graph pixels. Returns
    crossing node -> the index into ``_PAIRINGS`` of the ruled-out pairing (ports in ``_best_walk``'s order).
    """
    deg = degrees(g)
    out = {}
    for n in (n for n in range(len(g.node_rc)) if deg.get(n, 0) == 4):
        if float(waist_px(np.asarray(g.node_rc[n], float)[None])[0]) < _KISS_WAIST * width_px:
            continue
        ports = ports_at(g, n)
        dirs = [port_direction(g.branches[b], e, reach, g.node_rc[n], skip + g.node_radius.get(n, 0.0)) for b, e in ports]
        order = np.argsort([np.arctan2(d[0], d[1]) for d in dirs])
        across = {frozenset((int(order[0]), int(order[2]))), frozenset((int(order[1]), int(order[3])))}
        for k, pairs in enumerate(_PAIRINGS):
            if {frozenset(p) for p in pairs} == across:
                out[n] = k
    return out
