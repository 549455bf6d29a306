# Topic map for `relnav import rosbag BAG --topics uwb_driver.yaml --out LOG`:
# a rig with ntu-aris `uwb_driver` (the UWB driver of the ICRA 2018 paper's
# rig, message `uwb_driver/UwbRange`) and PX4/MAVROS-style sensors. Copy it,
# then change the topic names (and the ids below) to your recording's.
# Format: docs/rosbag.md.

time: header            # stamps from each message's header (or: receive)

# The UwbRange layout, so that bags without embedded definitions (ROS 2
# sqlite3) can be read; ROS 1 bags carry it themselves.
definitions:
  uwb_driver/msg/UwbRange: |
    std_msgs/Header header
    uint16 msgid
    uint8 requester_id
    uint8 responder_id
    int8 requester_idx
    int8 responder_idx
    uint8 range_status
    uint8 antenna
    uint16 stopwatch_time
    float32 distance
    float32 coarse_range
    float32 filtered_range
    float32 distance_err
    float32 coarse_range_err
    float32 filtered_range_err
    float32 distance_dot
    float32 distance_dot_err
    uint8 range_meas_type
    uint16 requester_led_flag
    uint16 responder_led_flag
    uint16 noise
    uint16 vpeak
    int32 coarse_tof_in_bins
    uint32 uwb_time
    geometry_msgs/Point requester_location
    geometry_msgs/Point responder_location
    geometry_msgs/Point rqst_antenna_offset
    geometry_msgs/Point rspd_antenna_offset

topics:
  uwb:
    topic: /uwb_endorange_info
    type: uwb_driver/msg/UwbRange
    fields:
      requester_id: requester_id       # the requesting node (on the MAV)
      antenna: antenna                 # which of its antennas ranged
      responder_id: responder_id       # the responding node (on the target)
      range: distance                  # m
      range_err: distance_err          # m, the driver's error estimate
      requester_offset: rqst_antenna_offset   # antenna in the MAV's body frame, m
      responder_offset: rspd_antenna_offset   # antenna in the target's frame, m
    # relnav requester index k = position of [requester id, antenna] here;
    # leave out to take the pairs seen in the bag, sorted.
    # requesters: [[1, 0], [1, 1], [2, 0], [2, 1]]
    # responders: [100, 101]
    # max_range_err: 0.3               # drop ranges the driver rates worse
  imu: {topic: /mavros/imu/data_raw, type: sensor_msgs/msg/Imu}
  rangefinder: {topic: /mavros/distance_sensor/lidarlite_pub, type: sensor_msgs/msg/Range}
  baro: {topic: /mavros/imu/static_pressure, type: sensor_msgs/msg/FluidPressure}
  mag: {topic: /mavros/imu/mag, type: sensor_msgs/msg/MagneticField}
  truth: {topic: /vicon/drone/pose, type: geometry_msgs/msg/PoseStamped}
  # Optical flow has no standard message: name a field for each column. The
  # values must already be relnav's flow (body velocity over ground divided
  # by height, 1/s, x forward, y left); a leading `-` negates a field.
  # flow:
  #   topic: /flow
  #   type: my_msgs/msg/Flow
  #   fields: {flow_x: -rate_y, flow_y: rate_x, quality: quality}
