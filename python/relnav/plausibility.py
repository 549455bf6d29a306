"""Plausibility of a log's ranges against the rig and against each other.

A range file can be well formed and still be wrong in ways the filter
cannot tell apart from a real flight: antenna indices swapped in the
firmware, a responder whose ranges carry a large offset, a radio that
reports a stuck or placeholder value. These checks look at the ranges
alone, a block at a time (bounded memory), and end in warnings:

* **geometry**: two ranges from one requester to two responders (or from
  two requesters to one responder) taken within ``PAIR_WINDOW_S`` of each
  other cannot differ by more than the distance between those two antennas,
  plus ``GEOMETRY_SLACK_M`` for the motion in between and the noise. The
  share of ranges that break this is the share no geometry could explain.
* **stuck values**: a range exactly equal to the previous range of the same
  antenna pair; a working radio with millimetre resolution repeats itself
  a few percent of the time, a stuck one always.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["GATED_WARNING_SHARE", "RangePlausibility", "sensor_warnings"]

PAIR_WINDOW_S = 0.1
"""Two ranges this close in time are compared, s."""
GEOMETRY_SLACK_M = 0.5
"""Allowance for motion between the two ranges and their noise, m."""
WARN_SHARE = 0.10
"""A share of implausible ranges above this gives a warning."""
STUCK_SHARE = 0.5
"""A share of exact repeats above this gives a warning."""


class RangePlausibility:
    """Accumulates the checks over the blocks of ``uwb.csv`` (:meth:`add`)
    and reports them (:meth:`warnings`)."""

    def __init__(self, rig: Mapping[str, Any]) -> None:
        self.requesters = np.asarray(rig["requesters_b"], dtype=np.float64).reshape(-1, 3)
        self.responders = np.asarray(rig["responders_t"], dtype=np.float64).reshape(-1, 3)
        self.n_resp = len(self.responders)
        self.total = 0
        self.compared = 0
        self.unexplained = 0
        self.repeats = 0
        self.followed = 0
        self.repeated_value: float | None = None
        # last (t, range) of each pair, carried from block to block
        pairs = len(self.requesters) * self.n_resp
        self._last_t = np.full(pairs, -np.inf)
        self._last_r = np.full(pairs, np.nan)

    def add(self, values: np.ndarray, _lines: Any = None) -> None:
        """One block of uwb rows ``t, requester, responder, range``."""
        if len(values) == 0:
            return
        t = values[:, 0]
        req = values[:, 1].astype(np.int64)
        resp = values[:, 2].astype(np.int64)
        r = values[:, 3]
        pair = req * self.n_resp + resp
        self.total += len(values)
        n = len(values)
        index = np.arange(n)
        for q in range(len(self._last_t)):
            q_req, q_resp = divmod(q, self.n_resp)
            mine = pair == q
            # the latest earlier row of pair q before each row (-1: the carried one)
            marks = np.where(mine, index, -1)
            last = np.maximum.accumulate(np.concatenate([[-1], marks[:-1]]))
            prev_t = np.where(last >= 0, t[np.maximum(last, 0)], self._last_t[q])
            prev_r = np.where(last >= 0, r[np.maximum(last, 0)], self._last_r[q])
            # exact repeats of the same pair
            same = mine & np.isfinite(prev_r)
            self.followed += int(np.count_nonzero(same))
            repeat = same & (prev_r == r)
            count = int(np.count_nonzero(repeat))
            if count:
                self.repeats += count
                self.repeated_value = float(r[repeat][0])
            # another pair sharing an antenna, close in time
            share_req = (req == q_req) & (resp != q_resp)
            share_resp = (resp == q_resp) & (req != q_req)
            close = (share_req | share_resp) & (t - prev_t <= PAIR_WINDOW_S) & np.isfinite(prev_r)
            if close.any():
                spacing = np.where(
                    share_req,
                    np.linalg.norm(self.responders[resp] - self.responders[q_resp], axis=1),
                    np.linalg.norm(self.requesters[req] - self.requesters[q_req], axis=1),
                )
                bad = close & (np.abs(r - prev_r) > spacing + GEOMETRY_SLACK_M)
                self.compared += int(np.count_nonzero(close))
                self.unexplained += int(np.count_nonzero(bad))
            if mine.any():
                k = int(np.flatnonzero(mine)[-1])
                self._last_t[q], self._last_r[q] = t[k], r[k]

    def summary(self) -> dict[str, Any]:
        """The counts, for ``--json``."""
        return {
            "ranges": self.total,
            "compared": self.compared,
            "unexplained_by_geometry": self.unexplained,
            "exact_repeats": self.repeats,
        }

    def warnings(self) -> list[str]:
        """One line per failed check."""
        out = []
        if self.compared and self.unexplained / self.compared > WARN_SHARE:
            share = 100.0 * self.unexplained / self.compared
            out.append(
                f"uwb: {self.unexplained} of {self.compared} ranges ({share:.0f}%) differ from a "
                f"range of another pair sharing an antenna, taken within {PAIR_WINDOW_S:g} s, by "
                f"more than the rig's antenna spacing allows (+{GEOMETRY_SLACK_M:g} m): no "
                "geometry explains them; check the antenna positions, indices and range_offsets "
                "in rig.yaml"
            )
        if self.followed and self.repeats / self.followed > STUCK_SHARE:
            share = 100.0 * self.repeats / self.followed
            out.append(
                f"uwb: {self.repeats} of {self.followed} ranges ({share:.0f}%) repeat the previous "
                f"range of their antenna pair exactly (e.g. {self.repeated_value:g} m): a stuck "
                "or placeholder value?"
            )
        return out


GATED_WARNING_SHARE = 0.10
"""A sensor with more than this share of its measurements gated or invalid
gets a warning after ``relnav run``."""


def sensor_warnings(counters: Mapping[str, Mapping[str, int]]) -> list[str]:
    """One line per sensor with more than ``GATED_WARNING_SHARE`` of its
    measurements gated (rejected as outliers) or invalid."""
    lines = []
    for name, row in counters.items():
        if name in ("integrity", "learned"):
            continue
        total = sum(int(value) for value in row.values())
        bad = int(row.get("gated", 0)) + int(row.get("invalid", 0))
        if total and bad / total > GATED_WARNING_SHARE:
            lines.append(
                f"{name}: {bad} of {total} measurements ({100.0 * bad / total:.0f}%) were "
                f"gated ({row.get('gated', 0)}) or invalid ({row.get('invalid', 0)}): check "
                "the rig and the noise settings against this sensor's data"
            )
    return lines
