"""`relnav import rosbag`: bags written with rosbags itself (ROS 1, ROS 2
sqlite3 and MCAP) come back as the log they were made from; a map that does
not fit the bag is one line."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from relnav.importers.rosbag import ISA_P0_PA
from relnav.logio import read_log, write_log

pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# Requester index k of the simulated rig = node 1 + k // 2, antenna k % 2;
# responder index j = node 100 + j: ids as a real rig numbers them.
NODE0, RESPONDER0 = 1, 100
T0_NS = 1_700_000_000_123_456_000


# An optical-flow message of no standard package, read through `fields:`
# (its x and y swapped and one negated, as a driver's axes may be).
FLOW_MSG = "std_msgs/Header header\nfloat64 rate_x\nfloat64 rate_y\nfloat32 quality\n"


def _packaged_map() -> dict:
    text = resources.files("relnav.data.rosbag").joinpath("uwb_driver.yaml").read_text()
    topic_map = yaml.safe_load(text)
    topic_map["definitions"]["test_msgs/msg/Flow"] = FLOW_MSG
    topic_map["topics"]["flow"] = {
        "topic": "/flow",
        "type": "test_msgs/Flow",
        "fields": {"flow_x": "-rate_y", "flow_y": "rate_x", "quality": "quality"},
    }
    return topic_map


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    pytest.importorskip("relnav._core")
    from relnav.scenarios import simulate

    flight = simulate("static-square-0.9", 4, duration=6.0, setpoints="generated")
    folder = tmp_path_factory.mktemp("bag") / "log"
    write_log(folder, flight.rig, flight.streams, flight.truth)
    return folder


def _typestore():
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    definition = _packaged_map()["definitions"]["uwb_driver/msg/UwbRange"]
    typestore.register(get_types_from_msg(definition, "uwb_driver/msg/UwbRange"))
    typestore.register(get_types_from_msg(FLOW_MSG, "test_msgs/msg/Flow"))
    return typestore


def _messages(log, typestore):
    """(topic, msgtype, stamp ns, message) of every row of the log."""
    T = typestore.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vector3, Point = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"]
    Quaternion, Pose = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    zero9 = np.zeros(9)

    def header(t: float):
        ns = T0_NS + round(t * 1e6) * 1000
        return ns, Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="base")

    requesters, responders = log.rig["requesters_b"], log.rig["responders_t"]
    for t, i, j, distance in log.streams["uwb"]:
        ns, h = header(t)
        i, j = int(i), int(j)
        message = T["uwb_driver/msg/UwbRange"](
            header=h, msgid=0, requester_id=NODE0 + i // 2, responder_id=RESPONDER0 + j,
            requester_idx=0, responder_idx=0, range_status=0, antenna=i % 2,
            stopwatch_time=0, distance=distance, coarse_range=0.0, filtered_range=0.0,
            distance_err=0.05, coarse_range_err=0.0, filtered_range_err=0.0,
            distance_dot=0.0, distance_dot_err=0.0, range_meas_type=0,
            requester_led_flag=0, responder_led_flag=0, noise=0, vpeak=0,
            coarse_tof_in_bins=0, uwb_time=0,
            requester_location=Point(x=0.0, y=0.0, z=0.0),
            responder_location=Point(x=0.0, y=0.0, z=0.0),
            rqst_antenna_offset=Point(*requesters[i]), rspd_antenna_offset=Point(*responders[j]),
        )  # fmt: skip
        yield "/uwb_endorange_info", "uwb_driver/msg/UwbRange", ns, message
    for t, gx, gy, gz, ax, ay, az in log.streams["imu"]:
        ns, h = header(t)
        message = T["sensor_msgs/msg/Imu"](
            header=h,
            orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=zero9,
            angular_velocity=Vector3(x=gx, y=gy, z=gz),
            angular_velocity_covariance=zero9,
            linear_acceleration=Vector3(x=ax, y=ay, z=az),
            linear_acceleration_covariance=zero9,
        )
        yield "/mavros/imu/data_raw", "sensor_msgs/msg/Imu", ns, message
    for t, flow_x, flow_y, quality in log.streams["flow"]:
        ns, h = header(t)
        message = T["test_msgs/msg/Flow"](header=h, rate_x=flow_y, rate_y=-flow_x, quality=quality)
        yield "/flow", "test_msgs/msg/Flow", ns, message
    for t, value in log.streams["rangefinder"]:
        ns, h = header(t)
        message = T["sensor_msgs/msg/Range"](
            header=h, radiation_type=1, field_of_view=0.05, min_range=0.05, max_range=40.0,
            range=value,
        )  # fmt: skip
        yield "/mavros/distance_sensor/lidarlite_pub", "sensor_msgs/msg/Range", ns, message
    for t, altitude in log.streams["baro"]:
        ns, h = header(t)
        pressure = ISA_P0_PA * (1.0 - altitude / 44330.77) ** (1.0 / 0.190263)
        message = T["sensor_msgs/msg/FluidPressure"](
            header=h, fluid_pressure=pressure, variance=0.0
        )
        yield "/mavros/imu/static_pressure", "sensor_msgs/msg/FluidPressure", ns, message
    for t, mx, my, mz in log.streams["mag"]:
        ns, h = header(t)
        message = T["sensor_msgs/msg/MagneticField"](
            header=h, magnetic_field=Vector3(x=mx, y=my, z=mz), magnetic_field_covariance=zero9
        )
        yield "/mavros/imu/mag", "sensor_msgs/msg/MagneticField", ns, message
    for t, px, py, pz, _vx, _vy, _vz, qw, qx, qy, qz in log.truth:
        ns, h = header(t)
        pose = Pose(
            position=Point(x=px, y=py, z=pz), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)
        )
        message = T["geometry_msgs/msg/PoseStamped"](header=h, pose=pose)
        yield "/vicon/drone/pose", "geometry_msgs/msg/PoseStamped", ns, message


def _write_bag(log, path: Path, kind: str, skip: tuple[str, ...] = ()) -> Path:
    typestore = _typestore()
    messages = sorted(
        (m for m in _messages(log, typestore) if m[0] not in skip), key=lambda m: m[2]
    )
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        path = path.with_suffix(".bag")
        with Writer(path) as writer:
            connections = {}
            for topic, msgtype, ns, message in messages:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
                writer.write(connections[topic], ns, typestore.serialize_ros1(message, msgtype))
        return path
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        connections = {}
        for topic, msgtype, ns, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(connections[topic], ns, typestore.serialize_cdr(message, msgtype))
    return path


def _map(tmp_path: Path, change=None) -> Path:
    topic_map = _packaged_map()
    if change is not None:
        change(topic_map)
    path = tmp_path / "topics.yaml"
    path.write_text(yaml.safe_dump(topic_map, sort_keys=False))
    return path


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_a_bag_comes_back_as_its_log(source: Path, tmp_path: Path, kind: str, run_relnav) -> None:
    original = read_log(source)
    bag = _write_bag(original, tmp_path / "flight", kind)
    out = tmp_path / "imported"
    result = run_relnav("import", "rosbag", bag, "--topics", _map(tmp_path), "--out", out)
    assert result.returncode == 0, result.stderr
    imported = read_log(out)
    assert sorted(imported.streams) == sorted(original.streams)
    for name, values in original.streams.items():
        expected, got = values.copy(), imported.streams[name].copy()
        if name in ("uwb", "rangefinder", "flow"):
            # float32 in the message: the round trip is exact in float32
            # (9 significant digits in the file read back to the same float32).
            expected[:, -1] = expected[:, -1].astype(np.float32)
            got[:, -1] = got[:, -1].astype(np.float32)
        if name == "baro":
            # Altitude -> pressure -> altitude: float64 arithmetic, not bits.
            np.testing.assert_allclose(imported.streams[name], expected, rtol=0, atol=1e-6)
        else:
            np.testing.assert_array_equal(got, expected, err_msg=name)
    # The rig's antennas come from the messages' offsets (float64 Points).
    for key in ("requesters_b", "responders_t"):
        np.testing.assert_array_equal(imported.rig[key], original.rig[key])
    # Truth: poses exact; velocity from central differences of the poses.
    np.testing.assert_array_equal(imported.truth[:, :4], original.truth[:, :4])
    np.testing.assert_array_equal(imported.truth[:, 7:], original.truth[:, 7:])
    velocity = np.gradient(original.truth[:, 1:4], original.truth[:, 0], axis=0)
    np.testing.assert_allclose(imported.truth[:, 4:7], velocity, rtol=1e-6, atol=1e-6)
    assert np.abs(imported.truth[:, 4:7] - original.truth[:, 4:7]).max() < 0.05


def _one_line(result, *needles: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in result.stderr, result.stderr


def test_a_map_that_does_not_fit_the_bag_is_one_line(
    source: Path, tmp_path: Path, run_relnav
) -> None:
    original = read_log(source)
    skip = ("/mavros/imu/mag", "/mavros/imu/static_pressure", "/flow")
    bag = _write_bag(original, tmp_path / "flight", "mcap", skip=skip)
    out = tmp_path / "imported"

    def run(change):
        return run_relnav("import", "rosbag", bag, "--topics", _map(tmp_path, change), "--out", out)

    # A topic the bag does not have (the map's example also names baro).
    def without_flow(m):
        del m["topics"]["flow"]

    _one_line(run(without_flow), "baro", "/mavros/imu/static_pressure", "is not in")

    def without_baro(m):
        del m["topics"]["baro"]
        del m["topics"]["flow"]

    # Missing: the bag has no magnetometer messages on the mapped topic.
    _one_line(run(without_baro), "mag", "/mavros/imu/mag", "is not in")

    def mistyped(m):
        without_baro(m)
        del m["topics"]["mag"]
        m["topics"]["rangefinder"]["type"] = "sensor_msgs/msg/Imu"

    _one_line(run(mistyped), "rangefinder", "carries sensor_msgs/msg/Range")

    def unknown_stream(m):
        m["topics"]["sonar"] = {"topic": "/sonar", "type": "sensor_msgs/msg/Range"}

    _one_line(run(unknown_stream), "unknown stream 'sonar'")

    def bad_field(m):
        without_baro(m)
        del m["topics"]["mag"]
        m["topics"]["uwb"]["fields"]["range"] = "distanse"

    _one_line(run(bad_field), "no field 'distanse'", "distance")

    def no_uwb(m):
        del m["topics"]["uwb"]

    _one_line(run(no_uwb), "no 'uwb' topic")
    assert not out.exists()


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (bytes(range(256)) * 64, "not a ROS bag: a ROS 1 bag file starts with '#ROSBAG V2.0'"),
        (b"t,requester,responder,range\n0,0,0,1\n", "not a ROS bag"),
        (b"\x00" * 100_000, "not a ROS bag"),
        (b"", "empty file: not a ROS bag"),
        (b"#ROSBAG V1.2\n\x00\x01", "a ROS bag of format 1.2"),
    ],
)
def test_a_file_that_is_not_a_bag_is_one_line_naming_it(
    tmp_path: Path, capsys, content: bytes, needle: str
) -> None:
    from relnav import cli

    bag = tmp_path / "garbage.bag"
    bag.write_bytes(content)
    out = tmp_path / "imported"
    argv = ["import", "rosbag", str(bag), "--topics", str(_map(tmp_path)), "--out", str(out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"relnav: {bag}: "), err
    assert needle in err[0]
    assert not out.exists()
