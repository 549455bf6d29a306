"""relnav against the same filter written the way a user would without it:
FilterPy's ``ExtendedKalmanFilter`` with numpy, on the same simulated log.

The FilterPy filter is relnav's model (docs/models.md): an error-state EKF
with the nominal attitude kept beside FilterPy's additive state and reset
after every update, strapdown IMU prediction (the paper's (2)–(4)), UWB
ranges (7), optical flow (8), rangefinder (9), barometer (10) and
magnetometer (5), with the same noise, the same Jacobians and the events in
the same order (each measurement fused at its own time after predicting with
the last IMU sample). It starts from the true state at the first IMU sample
(relnav starts itself by multilateration); it has no gates, no robust loss
and no reorder window, which only makes it cheaper. Both are timed over the
whole log, every event, best of ``--repeats`` for relnav (FilterPy once: it
takes seconds); both errors are printed to show the two filters agree.

    pip install '.[bench]'        # filterpy
    python bench/filterpy_compare.py [--duration 60] [--seed 1]
"""

from __future__ import annotations

import argparse
import heapq
import json
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from relnav import _core

GRAVITY_W = np.array([0.0, 0.0, -9.81])
ATT, VEL, POS, BG, BA, B0 = 0, 3, 6, 9, 12, 15
DIM = 16
ORDER = {"target": 0, "imu": 1, "attitude": 2, "uwb": 3, "flow": 4, "rangefinder": 5, "baro": 6, "mag": 7}  # fmt: skip


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_exp(theta: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(theta)
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * theta)])
    axis = theta / angle
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * axis)])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class RelativeEKF(ExtendedKalmanFilter):
    """relnav's error-state model on FilterPy: ``x`` = [δθ, v_tb_w, p_tb_w,
    b_g, b_a, b0], the attitude ``q_wb`` (w-first) kept nominally."""

    def __init__(self, config: dict, truth_row: np.ndarray) -> None:
        super().__init__(dim_x=DIM, dim_z=1)
        self.noise = config["noise"]
        self.requesters_b = np.array(config["requesters_b"], dtype=float)
        self.responders_t = np.array(config["responders_t"], dtype=float)
        self.target_height = config.get("target_height", 0.0)
        m_w = np.array(config.get("mag_field_w", [1.0, 0.0, 0.0]))
        self.m_w = m_w / np.linalg.norm(m_w)
        self.q = np.array(truth_row[7:11], dtype=float)
        self.x = np.zeros(DIM)
        self.x[VEL : VEL + 3] = truth_row[4:7]
        self.x[POS : POS + 3] = truth_row[1:4]
        initial = {
            "position_sigma": 0.5, "velocity_sigma": 0.5, "attitude_sigma": 0.1,
            "yaw_sigma": 0.2, "gyro_bias_sigma": 0.01, "accel_bias_sigma": 0.1,
        }  # fmt: skip
        initial.update(config.get("initial", {}))
        sig = np.zeros(DIM)
        sig[ATT : ATT + 3] = [initial["attitude_sigma"]] * 2 + [initial["yaw_sigma"]]
        sig[VEL : VEL + 3] = initial["velocity_sigma"]
        sig[POS : POS + 3] = initial["position_sigma"]
        sig[BG : BG + 3] = initial["gyro_bias_sigma"]
        sig[BA : BA + 3] = initial["accel_bias_sigma"]
        self.P = np.diag(sig**2)
        self.baro_started = False

    # -- prediction: the paper's (2)-(4), Solà's error-state transition ----
    def propagate(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> None:
        n = self.noise
        omega = gyro - self.x[BG : BG + 3]
        f_b = accel - self.x[BA : BA + 3]
        r_wb = quat_to_matrix(self.q)
        d_vel_d_att = -r_wb @ skew(f_b)
        F = np.eye(DIM)
        F[ATT : ATT + 3, ATT : ATT + 3] = quat_to_matrix(quat_exp(omega * dt)).T
        F[ATT : ATT + 3, BG : BG + 3] = -(np.eye(3) - 0.5 * skew(omega * dt)) * dt
        F[VEL : VEL + 3, ATT : ATT + 3] = d_vel_d_att * dt
        F[VEL : VEL + 3, BA : BA + 3] = -r_wb * dt
        F[POS : POS + 3, VEL : VEL + 3] = np.eye(3) * dt
        F[POS : POS + 3, ATT : ATT + 3] = d_vel_d_att * (0.5 * dt * dt)
        F[POS : POS + 3, BA : BA + 3] = -r_wb * (0.5 * dt * dt)
        q = np.zeros(DIM)
        q[ATT : ATT + 3] = n["gyro"] ** 2 * dt
        q[VEL : VEL + 3] = (n["accel"] ** 2 + n["target_accel"] ** 2) * dt
        q[BG : BG + 3] = n["gyro_bias_rw"] ** 2 * dt
        q[BA : BA + 3] = n["accel_bias_rw"] ** 2 * dt
        q[B0] = n["baro_offset_rw"] ** 2 * dt if self.baro_started else 0.0
        self.F = F
        self.Q = np.diag(q)
        self.predict(u=(omega, f_b, r_wb, dt))

    def predict_x(self, u=0) -> None:
        omega, f_b, r_wb, dt = u
        a_w = r_wb @ f_b + GRAVITY_W
        self.x[POS : POS + 3] += self.x[VEL : VEL + 3] * dt + 0.5 * a_w * dt * dt
        self.x[VEL : VEL + 3] += a_w * dt
        self.q = quat_mul(self.q, quat_exp(omega * dt))
        self.q /= np.linalg.norm(self.q)

    def reset(self) -> None:
        """Inject the attitude error into the nominal quaternion."""
        self.q = quat_mul(self.q, quat_exp(self.x[ATT : ATT + 3]))
        self.q /= np.linalg.norm(self.q)
        self.x[ATT : ATT + 3] = 0.0

    # -- measurements --------------------------------------------------------
    def uwb(self, requester: int, responder: int, rng: float) -> None:
        r_wb = quat_to_matrix(self.q)
        a_i_b = self.requesters_b[requester]
        a_j_t = self.responders_t[responder]

        def hx(x):
            return np.array([np.linalg.norm(x[POS : POS + 3] + r_wb @ a_i_b - a_j_t)])

        def jacobian(x):
            r_w = x[POS : POS + 3] + r_wb @ a_i_b - a_j_t
            u = r_w / np.linalg.norm(r_w)
            h = np.zeros((1, DIM))
            h[0, ATT : ATT + 3] = -(u @ r_wb @ skew(a_i_b))
            h[0, POS : POS + 3] = u
            return h

        self.update(np.array([rng]), jacobian, hx, R=self.noise["uwb_range"] ** 2)
        self.reset()

    def flow(self, flow_x: float, flow_y: float) -> None:
        r_bw = quat_to_matrix(self.q).T
        height = self.x[POS + 2] + self.target_height
        if height < 0.2:
            return

        def hx(x):
            u_b = r_bw @ x[VEL : VEL + 3]
            return u_b[:2] / (x[POS + 2] + self.target_height)

        def jacobian(x):
            h_ = x[POS + 2] + self.target_height
            u_b = r_bw @ x[VEL : VEL + 3]
            h = np.zeros((2, DIM))
            h[:, ATT : ATT + 3] = (skew(u_b) / h_)[:2]
            h[:, VEL : VEL + 3] = (r_bw / h_)[:2]
            h[:, POS + 2] = -(u_b[:2] / h_) / h_
            return h

        self.update(np.array([flow_x, flow_y]), jacobian, hx, R=np.eye(2) * self.noise["flow"] ** 2)
        self.reset()

    def rangefinder(self, rng: float) -> None:
        r_wb = quat_to_matrix(self.q)
        cos_tilt = r_wb[2, 2]
        if cos_tilt < np.cos(0.5):
            return

        def hx(x):
            return np.array([(x[POS + 2] + self.target_height) / cos_tilt])

        def jacobian(x):
            height = x[POS + 2] + self.target_height
            r3_b = r_wb.T @ np.array([0.0, 0.0, 1.0])
            h = np.zeros((1, DIM))
            h[0, ATT : ATT + 3] = np.cross(r3_b, [0.0, 0.0, 1.0]) * height / cos_tilt**2
            h[0, POS + 2] = 1.0 / cos_tilt
            return h

        self.update(np.array([rng]), jacobian, hx, R=self.noise["rangefinder"] ** 2)
        self.reset()

    def baro(self, altitude: float) -> None:
        if not self.baro_started:
            self.baro_started = True
            self.x[B0] = altitude - self.x[POS + 2]
            p_zz = self.P[POS + 2, POS + 2]
            self.P[B0, B0] = p_zz + self.noise["baro"] ** 2
            self.P[B0, POS + 2] = self.P[POS + 2, B0] = -p_zz
            return
        h = np.zeros((1, DIM))
        h[0, POS + 2] = h[0, B0] = 1.0
        self.update(
            np.array([altitude]),
            lambda x: h,
            lambda x: np.array([x[POS + 2] + x[B0]]),
            R=self.noise["baro"] ** 2,
        )
        self.reset()

    def mag(self, mag_b: np.ndarray) -> None:
        r_wb = quat_to_matrix(self.q)
        predicted = r_wb.T @ self.m_w
        h = np.zeros((3, DIM))
        h[:, ATT : ATT + 3] = skew(predicted)
        self.update(
            mag_b / np.linalg.norm(mag_b),
            lambda x: h,
            lambda x: predicted,
            R=np.eye(3) * self.noise["mag"] ** 2,
        )
        self.reset()


def run_filterpy(config: dict, streams: dict, truth: np.ndarray) -> tuple[int, np.ndarray]:
    """Every event through the FilterPy filter; (events, position rows t, x, y, z)."""
    sources = [_tag(streams[name], name) for name in streams if name in ORDER]
    kf = None
    t_state = None
    last_imu = None
    out = []
    count = 0
    for t, _, name, row in heapq.merge(*sources, key=lambda e: (e[0], e[1])):
        count += 1
        if kf is None:
            if name != "imu":
                continue
            kf = RelativeEKF(config, truth[0])
            t_state = t
        if last_imu is not None and t > t_state:
            kf.propagate(last_imu[0], last_imu[1], t - t_state)
            t_state = t
        if name == "imu":
            last_imu = (row[1:4], row[4:7])
            out.append([t, *kf.x[POS : POS + 3]])
        elif name == "uwb":
            kf.uwb(int(row[1]), int(row[2]), row[3])
        elif name == "flow":
            kf.flow(row[1], row[2])
        elif name == "rangefinder":
            kf.rangefinder(row[1])
        elif name == "baro":
            kf.baro(row[1])
        elif name == "mag":
            kf.mag(row[1:4])
    return count, np.array(out)


def _tag(rows: np.ndarray, name: str):
    rank = ORDER[name]
    for row in rows:
        yield row[0], rank, name, row


def rmse(positions: np.ndarray, truth: np.ndarray, settle: float) -> np.ndarray:
    keep = (truth[:, 0] >= settle) & (truth[:, 0] <= positions[-1, 0])
    t = truth[keep, 0]
    error = np.column_stack(
        [truth[keep, 1 + k] - np.interp(t, positions[:, 0], positions[:, 1 + k]) for k in range(3)]
    )
    return np.sqrt(np.mean(error**2, axis=0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="flight length, s")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5, help="relnav runs (best is kept)")
    args = parser.parse_args()
    streams, config_json = _core.simulate_flight(
        json.dumps({"duration": args.duration, "noise": json.loads(_core.PAPER_LOG_NOISE_JSON)}),
        args.seed,
    )
    truth = streams.pop("truth")
    config = json.loads(config_json)
    events = sum(len(v) for v in streams.values())

    best = float("inf")
    for _ in range(args.repeats):
        start = time.perf_counter()
        est, _ = _core.run_batch(config_json, streams)
        best = min(best, time.perf_counter() - start)
    est = np.asarray(est)
    relnav_rmse = rmse(est[:, :4], truth, 5.0)

    start = time.perf_counter()
    count, positions = run_filterpy(config, streams, truth)
    filterpy_seconds = time.perf_counter() - start
    filterpy_rmse = rmse(positions, truth, 5.0)

    relnav_rate = events / best
    filterpy_rate = count / filterpy_seconds
    print(f"{args.duration:g} s simulated flight (seed {args.seed}), {events} events")
    print(
        f"relnav run_batch        {best:8.4f} s  {relnav_rate:12,.0f} events/s  "
        f"RMSE x y z {' '.join(f'{v:.4f}' for v in relnav_rmse)} m"
    )
    print(
        f"FilterPy EKF + numpy    {filterpy_seconds:8.4f} s  {filterpy_rate:12,.0f} events/s  "
        f"RMSE x y z {' '.join(f'{v:.4f}' for v in filterpy_rmse)} m"
    )
    print(f"relnav is {relnav_rate / filterpy_rate:,.0f}x faster")


if __name__ == "__main__":
    main()
