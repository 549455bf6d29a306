"""Type stub of the native engine ``relnav._core`` (docs/engine-api.md).

Frames: ``w`` world z-up, ``b`` MAV body x-forward y-left z-up, ``t``
target. Quaternions are Hamilton, stored **w-first**. Arrays are float64.
"""

from collections.abc import Sequence
from typing import Any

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
    """Run a whole log: (estimate rows (m, len(ESTIMATE_COLUMNS)) at
    filter.output_rate, {sensor: {"fused", "gated", "late", "invalid", ...},
    "integrity": {"ambiguous_starts", "hypotheses_pruned", "monitor_alarms",
    "monitor_inflations", "monitor_restarts"}, "learned": what the engine
    learned, as Estimator.learned()}). Raises ValueError on a bad
    configuration or a wrongly shaped array."""

def run_batch_smoothed(
    config_json: str, streams: dict[str, npt.NDArray[np.float64]]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], dict[str, dict[str, int]]]:
    """Run a whole log through the filter and the RTS smoother (kinematic
    motion model only): (filtered rows, smoothed rows (m, len(ESTIMATE_COLUMNS)) at the
    same times, counters). Raises ValueError on a bad configuration, an
    inertial motion model, or a wrongly shaped array."""

class Estimator:
    """Streaming engine, fed one event at a time."""

    def __init__(self, config_json: str) -> None: ...
    def push(self, stream: str, row: Sequence[float]) -> None:
        """Offer one row of ``stream`` (the log format's columns)."""
    def push_block(self, sensors: npt.NDArray[np.int64], rows: npt.NDArray[np.float64]) -> None:
        """Offer n rows at once: ``sensors[i]`` is the index of row i's stream
        in ``STREAMS``, ``rows[i]`` holds that stream's columns first."""
    def take_rows(self) -> npt.NDArray[np.float64]:
        """The grid's estimate rows produced since the last call."""
    def flush(self) -> None:
        """Fuse everything held in the lag window and end the grid."""
    def estimate(self) -> npt.NDArray[np.float64] | None:
        """The latest estimate row (ESTIMATE_COLUMNS), or None before initialisation."""
    def counters(self) -> dict[str, dict[str, int]]: ...
    def learned(self) -> dict[str, Any]:
        """What the engine learned: "range_bias" (calibrated, learned, held or
        off), "range_biases" (per pair: requester, responder, bias, sigma, m),
        "noise_estimated", "noise" ({sensor: {"sigma_factor", "measurements"}}),
        "target_velocity", and "flow_scale" ({"factor", "sigma"}) when the
        flow scale factor is a state."""
    def initialized(self) -> bool:
        """True once the filter has started."""

def parse_csv_block(data: bytes, width: int, keep: int) -> npt.NDArray[np.float64] | None:
    """(n, keep) values of whole CSV lines of exactly ``width`` numeric
    fields, or None when any line is not that."""

def simulate_flight(sim_json: str, seed: int) -> tuple[dict[str, npt.NDArray[np.float64]], str]:
    """A synthetic flight with known truth: (the streams plus "truth" — t,
    px, py, pz, vx, vy, vz, qw, qx, qy, qz — and the estimator configuration
    JSON for the simulated rig, noise matched to the simulation). sim_json
    is relnav_sim::SimConfig as JSON, every key optional."""

def simulate_scenario(
    name: str,
    seed: int,
    setpoints: npt.NDArray[np.float64] | None = None,
    closed_loop: bool = True,
    duration: float | None = None,
    camera_json: str | None = None,
) -> tuple[dict[str, npt.NDArray[np.float64]], str]:
    """Fly scenario ``name`` of the paper's experiments (relnav_sim::scenarios),
    closed loop on relnav's estimate unless ``closed_loop`` is False;
    ``setpoints`` (n, 3) are the rows of its setpoint file (None: the generated
    equivalent); ``camera_json`` (JSON of relnav_sim::camera::CameraConfig)
    replaces the ideal flow sensor by the correlation flow of that camera's
    rendered frames. Returns the streams plus "truth", "reference" (t, p_ref_tb_w)
    and "target_path" (t, p_wt_w, yaw), and the estimator configuration JSON.
    Raises ValueError on an unknown name or bad setpoints."""

def list_scenarios() -> list[dict[str, str | None]]:
    """The scenario registry: name, table, row, setpoint_file, description."""

# Correlation flow (docs/flow.md)

FLOW_OUTPUT_COLUMNS: list[str]
"""t, shift_x, shift_y, psr, flow_x, flow_y, quality (``relnav flow``'s output)."""

ROTATION_SCALE_COLUMNS: list[str]
"""rotation, scale, rs_psr, yaw_rate, vz_over_h (appended with rotation_scale on)."""

PSR_VALID: float
"""Peak-to-sidelobe ratio above which a shift is valid (40, the paper's data)."""

class CorrelationFlow:
    """Correlation flow of a frame sequence, one frame at a time.

    ``options_json``: ``{"flow": {crop, sigma, lambda, label_sigma, window,
    subpixel, rotation_scale}, "camera": {"focal_px", "q_bc"}}``, flow keys
    optional. ``gyro``: (n, >= 4) rows t, gyro_x, gyro_y, gyro_z (rad/s,
    body) to de-rotate with. Raises ValueError on bad options."""

    def __init__(
        self,
        options_json: str,
        width: int,
        height: int,
        gyro: npt.NDArray[np.float64] | None = None,
    ) -> None: ...
    @property
    def columns(self) -> list[str]: ...
    @property
    def crop(self) -> tuple[int, int, int, int]:
        """(x, y, width, height) of the matched crop, px."""
    def push(
        self, t: float, frame: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float64], bool] | None:
        """Match a (height, width) C-contiguous float32 frame (intensities in
        [0, 1]) taken at t (s) against the previous one: None for the first
        frame, else (row in ``columns`` order, whether it was de-rotated)."""

def render_camera_frames(
    sim_json: str, camera_json: str, seed: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]:
    """The simulated downward camera's frames along the flight sim_json
    describes: (t (n,), frames (n, height, width) in [0, 1]). camera_json is
    relnav_sim::camera::CameraConfig as JSON, every key optional."""

def simulate_flight_camera(
    sim_json: str, camera_json: str, seed: int
) -> tuple[dict[str, npt.NDArray[np.float64]], str]:
    """simulate_flight with the flow stream from the rendered camera frames
    through the correlation flow (de-rotated with the simulated gyro)."""

def fault_scenarios() -> list[dict[str, Any]]:
    """The fault scenarios of the robustness study: name, description, duration (s)."""

def run_fault_scenario(
    name: str, seed: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], dict[str, dict[str, int]], int]:
    """Simulate fault scenario ``name`` and run the estimator on its events in
    arrival order: (estimate rows (m, len(ESTIMATE_COLUMNS)), truth (n, 11), counters, restarts)."""

def simulate_and_score(
    sim_json: str,
    seed: int,
    config_json: str | None = None,
    target_speed: float = 0.0,
    bound: bool = False,
    settle: float = 5.0,
) -> dict[str, Any]:
    """Simulate, estimate and score one flight in one call (relnav sweep)."""

def flight_position_bound(
    config_json: str,
    streams: dict[str, npt.NDArray[np.float64]],
    truth: npt.NDArray[np.float64],
    target_path: npt.NDArray[np.float64] | None = None,
    target_prior: str = "known_path",
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Posterior Cramér–Rao bound of the position along a flight (relnav.crlb)."""

def live_main(args: list[str]) -> int:
    """Run the relnav-live command line (program name first); returns the exit status."""

def config_schema() -> str:
    """The configuration schema (crates/relnav/src/config.rs) as a JSON list:
    one object per key with ``key``, ``section``, ``name``, ``type``,
    ``default`` (null when required), ``required``, ``unit``, ``min``,
    ``min_exclusive``, ``max``, ``choices`` and ``description``."""

def check_config(config_json: str) -> tuple[str, str] | None:
    """The engine's one check of a configuration (serde and
    ``Config::validate``): None when it is accepted, else ``(key path,
    problem)``, e.g. ``("noise.uwb_range", "must be > 0, got -1")``."""

# Scoring (relnav::metrics): the one implementation relnav eval and the
# simulator's scores share.

def error_stats(errors: npt.NDArray[np.float64]) -> dict[str, Any] | None:
    """``{"rmse", "sd", "mean"}`` per axis, ``"rmse_3d"`` and ``"n"`` of
    (n, 3) errors truth − estimate; None when there are none."""

def position_nees(
    errors: npt.NDArray[np.float64], covariances: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64] | None, int | None]:
    """``eᵀ P⁻¹ e`` per row of (n, 3) errors and (n, 3, 3) covariances, or
    ``(None, k)`` when covariance k is not positive definite."""

def effective_sample_size(series: npt.NDArray[np.float64]) -> int:
    """How many independent samples a time-correlated series is worth."""

def chi2_quantile(probability: float, dof: float) -> float:
    """χ² quantile; ValueError outside probability in (0, 1), dof > 0."""

def mean_chi2_band(count: int, dof: int, probability: float) -> tuple[float, float]:
    """Band holding the mean of ``count`` independent χ²(dof) samples."""

def nees_consistency(nees: npt.NDArray[np.float64], probability: float) -> dict[str, Any] | None:
    """``{"mean", "n_independent", "band": [low, high], "in_band"}``."""

# Constants defined once in the engine.
SETTLE_S: float
"""s at the start of a simulated flight that scoring skips."""
PAPER_UWB_CYCLE: float
"""s, the paper's UWB ranging cycle (eight ranges)."""
PAPER_UWB_STEP_SPACING: float
"""s, between the four ranging steps of a cycle."""
RESPONDER_HEIGHT: float
"""m, height of the paper's responders above the target frame origin."""
PAPER_LOG_NOISE_JSON: str
"""The simulator's noise of the paper's logs (``NoiseConfig::paper_logs``), JSON."""
NEES_BAND_PROBABILITY: float
"""Two-sided probability of relnav eval's NEES band."""
MAX_ANTENNAS: int
"""Most antennas in one of the configuration's antenna lists."""
DUPLICATE_ANTENNA_M: float
"""m: two antennas of one list closer than this are one antenna listed twice."""
