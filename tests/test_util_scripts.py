"""The lost-path finder shared by scripts/util_sensor_facts.py and
scripts/util_screen_bound.py, on a synthetic TDoA flight whose one
lengthened link is known."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


@pytest.fixture()
def screen_bound(monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPTS))
    import util_screen_bound

    yield util_screen_bound
    for name in ("util_screen_bound", "util_sensor_facts", "util_anchor_loss"):
        sys.modules.pop(name, None)


def _flight(extra_m: float, lost_link: int, lost_from: float, lost_to: float):
    """Eight anchors, a tag circling at 1.5 m, every anchor pair differenced
    each 20 ms; link ``lost_link`` reads ``extra_m`` long in
    ``[lost_from, lost_to)`` (diff = ‖p − r_b‖ − ‖p − r_a‖, so a difference
    with that anchor as b reads longer, as a it reads shorter)."""
    rng = np.random.default_rng(3)
    anchors_w = np.array([[x, y, z] for x in (-4.0, 4.0) for y in (-4.0, 4.0) for z in (0.2, 3.0)])
    t = np.arange(0.0, 10.0, 0.02)
    p_w = np.stack([np.cos(0.3 * t), np.sin(0.3 * t), np.full_like(t, 1.5)], axis=1)
    truth = np.column_stack([t, p_w, np.zeros((len(t), 3)), np.ones(len(t)), np.zeros((len(t), 3))])
    rows = []
    for k, tk in enumerate(t):
        for a in range(8):
            b = (a + 1 + k) % 8
            if a == b:
                continue
            ranges = np.linalg.norm(p_w[k] - anchors_w, axis=1)
            ranges[lost_link] += extra_m if lost_from <= tk < lost_to else 0.0
            rows.append([tk, 0, a, b, ranges[b] - ranges[a] + rng.normal(0.0, 0.02)])
    log = SimpleNamespace(
        rig={"responders_t": anchors_w.tolist(), "requesters_b": [[0.0, 0.0, 0.0]]},
        truth=truth,
        streams={"tdoa": np.array(rows)},
    )
    return log


def test_a_lengthened_link_is_lost_while_it_is_long_and_only_then(screen_bound) -> None:
    log = _flight(0.5, lost_link=5, lost_from=3.0, lost_to=6.0)
    lost = screen_bound.lost_rows(log)
    rows = log.streams["tdoa"]
    t, a, b = rows[:, 0], rows[:, 2].astype(int), rows[:, 3].astype(int)
    touches = (a == 5) | (b == 5)
    during = (t >= 3.1) & (t < 5.9)
    outside = (t < 2.9) | (t >= 6.1)
    assert lost[touches & during].mean() > 0.95
    assert lost[~touches].mean() < 0.02
    assert lost[outside].mean() < 0.02


def test_a_link_short_of_the_limit_is_kept(screen_bound) -> None:
    log = _flight(0.2, lost_link=5, lost_from=3.0, lost_to=6.0)
    assert screen_bound.lost_rows(log).mean() < 0.02
