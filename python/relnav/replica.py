"""A simulated replica of a recorded flight's ranges: the same antenna pairs
at the same times along the motion capture's trajectory, with an error
model instead of the real errors.

Each range becomes ``‖p + R_wb a_i − R_wt a_j‖ + o_ij + n + g_ij`` with the
truth's pose, the rig's calibration (``responders_t``, ``range_offsets``),
white noise ``n`` ~ N(0, σ_w²) and, per pair, the first-order Gauss–Markov
error ``g_ij`` of the simulator (``relnav_sim::sensors``: stationary σ_c,
``g ← φ g + σ_c √(1 − φ²) ν``, ``φ = e^(−Δt/τ)``). Every other stream is
the recorded one (these logs have no raw IMU to simulate from, and their
attitude, flow and rangefinder errors are what they are), so the replica
isolates what the range error model predicts: run with the same
configuration, its RMSE against the truth is the RMSE the model says the
flight should have.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from relnav.calibrate import _range_rows
from relnav.errormodel import ErrorModel
from relnav.logio import Log

__all__ = ["replica"]


def replica(log: Log, model: ErrorModel | None, white: float, seed: int) -> Log:
    """``log`` with its ranges replaced by simulated ones (module docstring):
    the error ``model``'s white and correlated parts, or, with ``model``
    None, white noise of σ ``white`` alone (the simulator's clean model)."""
    rows = _range_rows([log], [None])
    responders_t = np.asarray(log.rig["responders_t"], dtype=np.float64)
    offsets = log.rig.get("range_offsets") or []
    n_resp = len(responders_t)
    offset = np.array(
        [offsets[p // n_resp][p % n_resp] if offsets else 0.0 for p in rows.pair],
        dtype=np.float64,
    )
    rng = np.random.default_rng(seed)
    sigma_w = white if model is None else model.uwb_white
    ranges = rows.distance(responders_t) + offset + rng.normal(0.0, sigma_w, rows.t.size)
    if model is not None and model.uwb_correlated > 0.0:
        sigma, tau = model.uwb_correlated, model.correlation_time
        last: dict[int, tuple[float, float]] = {}
        slow = np.empty(rows.t.size)
        draws = rng.standard_normal(rows.t.size)
        for k, (t, pair) in enumerate(zip(rows.t, rows.pair)):
            previous = last.get(int(pair))
            if previous is None:
                g = sigma * draws[k]
            else:
                phi = np.exp(-max(t - previous[0], 0.0) / tau)
                g = phi * previous[1] + sigma * np.sqrt(1.0 - phi * phi) * draws[k]
            last[int(pair)] = (t, g)
            slow[k] = g
        ranges = ranges + slow
    uwb = np.column_stack([rows.t, rows.requester, rows.responder, ranges])
    streams = {**log.streams, "uwb": uwb}
    return dataclasses.replace(log, streams=streams)
