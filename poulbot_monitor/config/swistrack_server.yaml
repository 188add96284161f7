# Parameters of poulbot_monitor's swistrack_server node (ROS params-file format).
/**:
  ros__parameters:
    port: 3000                 # SwisTrack's port
    bind_address: "127.0.0.1"  # this machine only; "0.0.0.0" to serve other PCs
    token_file: ""             # first line = the $AUTH token; empty = control commands refused
    field_order: "classic"     # $PARTICLE fields: classic or 4.2
    robot_ids: ["poulbot1"]
    queue_sentences: 1000
    write_timeout_s: 5.0
    send_buffer_bytes: 262144
    max_clients: 32
    max_clients_per_address: 24  # unauthenticated connections one address may hold
    idle_timeout_s: 60.0         # a connection that sent no valid sentence and was sent nothing is closed
    auth_max_delay_s: 60.0       # the longest wait imposed on an address after wrong tokens
    service_timeout_s: 5.0
