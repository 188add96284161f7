# Parameters of poulbot_behavior's robot_bridge node (ROS params-file format). Ranges: see the node's PARAMETERS
# (`poulbot param describe /robot_bridge <name>`).
/**:
  ros__parameters:
    robot_id: poulbot1
    port_url: /dev/rfcomm0          # Bluetooth serial (rfcomm bind first), or socket://HOST:PORT
    baudrate: 115200
    table_file: ""                  # empty = config/aseba_table.yaml of this package
    reconnect_initial_s: 0.2
    reconnect_max_s: 5.0
    link_timeout_s: 2.0             # the program beats every HEARTBEAT_MS (0.2 s): silence means a dead link
    cmd_timeout_s: 0.5
    max_linear_mps: 0.3
    max_angular_radps: 3.0
    max_wheel_mps: 0.3
    wheel_base_m: 0.12
    ir_range_max_m: 0.25
    state_rate_hz: 10.0
