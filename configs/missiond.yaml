# missiond daemon config: `missiond run --config configs/missiond.yaml`.
# Every key is optional; the values shown are the embedded defaults unless marked "example".
# Command-line flags override these: --id --listen --connect --state-dir --mission --autostart
# --backend --vehicle-url --time-scale --rate.

# <id> in every Zenoh key: missiond/<id>/telemetry, missiond/<id>/cmd/<verb>, ...
id: uav

vehicle:
  # sim | fotokite | mavlink | mavsdk
  backend: sim
  # backend URL: fotokite tcp://host:port or serial:///dev/ttyACM0?baud=115200;
  # mavlink udpin://0.0.0.0:14540 or udpout://host:port; mavsdk udpout://host:port
  url: ""
  connect_timeout_s: 10.0
  takeoff_timeout_s: 30.0
  land_timeout_s: 60.0
  # the reel's capacity in metres (> 0). Every plan (cmd plan, start, --autostart, goto) must
  # fit min(the mission's tether.max_length, this) with a margin for sag, else it is refused
  # in one line naming both. null: the backend's reel_length_m setting (fotokite, mavlink,
  # mavsdk: unknown unless set); for the sim, the simulated reel (default: the mission's
  # tether.max_length)
  reel_length_m: null
  # passed to the backend: sim takes time_scale, seed, step_s and hal.sim.world.SimConfig
  # fields; fotokite and mavlink take their settings dataclass fields (reel_length_m among
  # them; vehicle.reel_length_m above overrides it)
  settings:
    time_scale: 1.0
    seed: 0

zenoh:
  # peer | client | router
  mode: peer
  listen: [tcp/127.0.0.1:7447]
  connect: []
  # a Zenoh json5/YAML config (e.g. configs/zenoh/daemon-mtls.json5); mode/listen/connect above
  # are applied on top of it
  config_file: ""
  multicast_scouting: false
  # link lease: a silent peer's liveliness token disappears after about this long
  lease_ms: 2000

telemetry:
  rate_hz: 20.0

control:
  rate_hz: 20.0
  # the executor corrects the sensed tether angles for catenary sag (the span's own weight).
  # Each mission's acceptance_radius (mission YAML, default 0.4 m) is the executor's waypoint
  # acceptance radius, for the mission's plan and its goto and return plans alike
  sag_compensation: true
  # missiond (default) or lab: the lab's executor that flew the paper's trials (its gains,
  # control law and waypoint rules, the mission's acceptance radius; docs/lab-executor.md)
  executor: missiond

# "" -> $STATE_DIRECTORY (systemd StateDirectory=) or ~/.local/state/missiond
state_dir: ""
# mission loaded at start-up; "" -> the bundled studio mission
mission: ""
# relative paths in the load command resolve here, and load reads only here and in the
# bundled configs ("" -> the daemon's working directory; from / the state dir's missions/)
missions_dir: ""
# plan and fly the start-up mission without waiting for the start command
autostart: false

planner:
  # null: each mission's own planner seed
  seed: null
  # plan and goto replies wait this long for the planner, then answer {"planning": true}
  reply_wait_s: 5.0
  # compile the planner kernels in the background while idle after start-up (telemetry
  # `kernels`); a first plan on a fresh install then does not wait on the compiler
  warm_up: true
  # compile the planner kernels in the background while idle after start-up (telemetry
  # `kernels`); a first plan on a fresh install then does not wait on the compiler
  warm_up: true

failsafe:
  # which fault leads to which action (hold | return | land), after how long (missiond.daemon.failsafe;
  # docs/reliability.md). A detected fault holds at once; its action follows after delay_s
  # unless the operator overrides (cmd/override) or the fault clears. The strongest action in
  # force wins (land > return > hold). "return" retraces the flown path, unwinding the
  # tether, and lands above the reel; "fallback" applies when no return can be planned.
  policy:
    stale_after_s: 0.5          # newest tether reading older than this: stale sensors
    stuck_after_s: 1.5          # readings unchanged this long while moving: stuck sensors
    tether_margin_m: 0.2        # reel length above tether.max_length + this: over length
    contact_slip_m: 0.5         # estimated tether cutting obstacles this much: contact slip
    waypoint_timeout_s: 30      # one waypoint this long while executing: waypoint timeout
    actions:
      stale_sensors: {action: land, delay_s: 5}
      stuck_sensors: {action: land, delay_s: 5}
      vehicle_link_lost: {action: hold, delay_s: 0}
      ground_robot_link_lost: {action: return, delay_s: 5, fallback: land}
      tether_over_length: {action: return, delay_s: 0, fallback: land}
      contact_slip: {action: hold, delay_s: 0}
      low_battery: {action: return, delay_s: 0, fallback: land}
      no_tether: {action: land, delay_s: 1}
      emergency_land: {action: land, delay_s: 0}
      waypoint_timeout: {action: return, delay_s: 5, fallback: hold}
      journal_write_failed: {action: hold, delay_s: 0}   # never fly on without a journal
  # shorthands still read (each acts at once, and may not repeat a fault named above):
  # stale_sensors | tether_over_length | vehicle_link_lost | ground_link_lost: hold | land |
  # return; stale_sensors_s and tether_margin_m as policy.stale_after_s / tether_margin_m
  # the ground robot's liveliness token ({id} -> the vehicle id); its loss, after it has been
  # seen once, is the ground_robot_link_lost fault (cause ground_link_lost). "" -> not watched
  ground_token: "groundrobot/{id}/alive"
  # SIGTERM (systemctl stop): land then exit, or hold and exit (the journal resumes on restart)
  on_sigterm: land
  # after the last waypoint: land, or hold there waiting for goto
  on_complete: land

# the ROS 2 face (docs/ros2.md): the node <namespace>/missiond on this Zenoh session, speaking
# rmw_zenoh_cpp's wire format, so a robot with RMW_IMPLEMENTATION=rmw_zenoh_cpp sees the topics
# <ns>/pose, tether, contacts, state, path, diagnostics and calls the services <ns>/pause,
# resume, land, abort (std_srvs/srv/Trigger) and <ns>/goto, answered by the same dispatch
# (rate limits, state checks) as cmd/<verb>. With mTLS, the ACL must grant the ROS 2 keys too.
ros2:
  enabled: false
  # ROS_DOMAIN_ID of the robot: 0..232
  domain_id: 0
  # e.g. /uav; null: /<id> (an id with '-' or a leading digit needs one set here)
  namespace: null
  # the robot's reel pose (geometry_msgs/msg/PoseStamped), absolute (e.g. /robot/reel_pose)
  # or relative to the namespace; the latest is kept and logged (no reel motion from it yet).
  # null: not subscribed
  reel_pose_topic: null
