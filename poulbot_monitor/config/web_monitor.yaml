# Parameters of poulbot_monitor's web_monitor node (ROS params-file format).
/**:
  ros__parameters:
    host: 127.0.0.1        # loopback: watch from another PC through an SSH tunnel, or set 0.0.0.0
    port: 8080
    allowed_hosts: ""      # names remote browsers use, comma-separated (e.g. arena-pc.lab); loopback is always served
    max_connections: 64
    handshake_timeout_s: 5.0
    idle_timeout_s: 30.0
    token_max_delay_s: 30.0
    web_root: ""           # empty = the package's web/ folder
    robot_ids: [poulbot1]
    behavior_node: behavior
    token_file: ""         # e.g. /etc/poulbot/monitor.token; empty = view only
    arena_size_m: 3.0
    trail_length: 20
    event_count: 20
    max_rate_hz: 30.0
    idle_rate_hz: 2.0
    service_timeout_s: 5.0
    parameter_refresh_s: 5.0
