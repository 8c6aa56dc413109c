"""Who is who, frame to frame: the assignment, the unseen gate and a person joined by someone."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.track.association import FLAG_SIZE, AssociationSettings, MultiPersonTracker, assign

HIST = np.full((1, 48), 1 / 48, np.float32)


def test_assign_keeps_a_cheap_match_rather_than_making_more():
    """Two people, three detections: the first person is close to detection 0 and could just pass
    for detection 2, the second could just pass for detection 0. The cheap match is kept and the
    second person left unmatched (a matching of as many as possible pairs both expensively)."""
    inf = np.inf
    cost = np.array([[0.26, inf, 1.29],
                     [1.46, inf, inf]])
    assert assign(cost, unmatched=1.5) == [(0, 0)]
    # a pair is only made below the cost of leaving both unmatched
    assert assign(np.array([[1.4]]), unmatched=1.5) == [(0, 0)]
    assert assign(np.array([[1.6]]), unmatched=1.5) == []
    assert assign(np.zeros((0, 3)), unmatched=1.5) == []
    assert sorted(assign(np.array([[0.1, 0.9], [0.8, 0.2]]), unmatched=1.5)) == [(0, 0), (1, 1)]


def _walk(mot: MultiPersonTracker, frames: range, x0: float, speed_px_s: float, h: float) -> None:
    for i in frames:
        mot.step(i, np.array([[x0 + speed_px_s * i / mot.fps, 100, h / 3, h]]), HIST, [[]])


@pytest.mark.parametrize("fps", [10.0, 30.0])
def test_the_unseen_gate_widens_per_second_not_per_frame(fps):
    """A person unseen for 0.3 s who reappears 1.4 heights from where they were is someone
    else at any frame rate (the gate: 0.8 heights + 1.5 per second unseen = 1.25 heights)."""
    h = 60.0
    for jump, same in ((1.4 * h, False), (1.0 * h, True)):
        mot = MultiPersonTracker(fps)
        _walk(mot, range(6), 100, 0.0, h)
        gap = round(0.3 * fps)
        for i in range(6, 6 + gap):
            mot.step(i, np.zeros((0, 4)), HIST[:0], [])
        _walk(mot, range(6 + gap, 9 + gap), 100 + jump, 0.0, h)
        assert (len(mot.active_) == 1) == same, (fps, jump)


def test_a_person_joined_by_someone_is_flagged_and_keeps_their_size():
    """A walker 60 px tall whose blob is joined for 0.5 s by someone behind them (90 px tall in
    all): those frames are flagged, the walker's filter keeps 60 px and they go on under their
    identity; joined for longer than ``grown_accept_s``, the taller box is taken as theirs."""
    fps, h = 30.0, 60.0
    s = AssociationSettings()
    mot = MultiPersonTracker(fps, s)
    _walk(mot, range(20), 100, 30.0, h)
    for i in range(20, 35):
        mot.step(i, np.array([[100 + i, 100 - 30, h / 3 + 10, h + 30]]), HIST, [[]])
    _walk(mot, range(35, 45), 100, 30.0, h)
    (t,) = mot.active_
    assert [FLAG_SIZE in f for f in t.flags] == [False] * 20 + [True] * 15 + [False] * 10
    assert t.x[3] == pytest.approx(h, rel=0.05)

    mot = MultiPersonTracker(fps, s)
    _walk(mot, range(20), 100, 30.0, h)
    long = round(2 * s.grown_accept_s * fps)
    for i in range(20, 20 + long):
        mot.step(i, np.array([[100 + i, 100 - 30, h / 3 + 10, h + 30]]), HIST, [[]])
    (t,) = mot.active_
    flagged = [FLAG_SIZE in f for f in t.flags[20:]]
    assert sum(flagged) == round(s.grown_accept_s * fps) and not any(flagged[-5:])
    assert t.x[3] == pytest.approx(h + 30, rel=0.05)


def test_a_person_seen_whole_again_after_a_part_is_not_taken_as_joined():
    """A walker whose legs are hidden for 1.5 s (a 40 px part of 60) and then seen whole again:
    the whole boxes are theirs, not a blob joined by someone (the tallest match of the last
    ``height_memory_s`` counts, not the filter shrunk by the part)."""
    fps, h = 30.0, 60.0
    mot = MultiPersonTracker(fps)
    _walk(mot, range(20), 100, 30.0, h)
    for i in range(20, 65):
        mot.step(i, np.array([[100 + i, 100, h / 3, 40.0]]), HIST, [[]])
    _walk(mot, range(65, 75), 100, 30.0, h)
    (t,) = mot.active_
    assert not any(FLAG_SIZE in f for f in t.flags)
    assert t.x[3] == pytest.approx(h, rel=0.05)


@pytest.mark.parametrize("name, value", [("max_growth", 1.0), ("gate", 0.0), ("height_memory_s", -1.0),
                                         ("hist_memory", 1.5), ("min_hits", 0)])
def test_settings_out_of_range_are_named(name, value):
    with pytest.raises(ValueError, match=name):
        MultiPersonTracker(10.0, AssociationSettings(**{name: value}))
