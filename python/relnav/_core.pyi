"""Type stub of the native engine ``relnav._core`` (docs/engine-api.md).

Frames: ``w`` world z-up, ``b`` MAV body x-forward y-left z-up, ``t``
target. Quaternions are Hamilton, stored **w-first**. Arrays are float64.
"""

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__version__: str

ESTIMATE_COLUMNS: list[str]
"""t, px, py, pz, vx, vy, vz, qw, qx, qy, qz, var_px, var_py, var_pz,
var_vx, var_vy, var_vz, cov_pxpy, cov_pxpz, cov_pypz"""

STREAMS: dict[str, list[str]]
"""Stream name -> its columns, exactly as in the log format."""

def run_batch(
    config_json: str, streams: dict[str, npt.NDArray[np.float64]]
) -> tuple[npt.NDArray[np.float64], dict[str, dict[str, int]]]:
    """Run a whole log: (estimate rows (m, 20) at filter.output_rate,
    {sensor: {"fused", "gated", "late", "invalid", ...}}). Raises ValueError
    on a bad configuration or a wrongly shaped array."""

class Estimator:
    """Streaming engine, fed one event at a time."""

    def __init__(self, config_json: str) -> None: ...
    def push(self, stream: str, row: Sequence[float]) -> None:
        """Offer one row of ``stream`` (the log format's columns)."""
    def flush(self) -> None:
        """Fuse everything held in the lag window."""
    def estimate(self) -> npt.NDArray[np.float64] | None:
        """The latest estimate row (20 values), or None before initialisation."""
    def counters(self) -> dict[str, dict[str, int]]: ...
    def initialized(self) -> bool:
        """True once the filter has started."""

def simulate_flight(sim_json: str, seed: int) -> tuple[dict[str, npt.NDArray[np.float64]], str]:
    """A synthetic flight with known truth: (the streams plus "truth" — t,
    px, py, pz, vx, vy, vz, qw, qx, qy, qz — and the estimator configuration
    JSON for the simulated rig, noise matched to the simulation). sim_json
    is relnav::sim::SimConfig as JSON, every key optional."""
