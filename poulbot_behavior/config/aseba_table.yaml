# The PoulBot robot program's ASEBA events, as the robot bridge uses them (poulbot.robot.aseba_table). This file
# is the one source of truth for the event names, ids and sizes: the program's `<event>` list in
# poulbot_behavior/aseba/*.aesl is written from it (`python -m poulbot.robot.aesl`), and a test checks that they
# agree. An event's id is its position in that list (Aseba numbers a program's events in order): 0, 1, 2...
#
# events.<name>: id = the user event type (0, 1, 2... in the order listed); direction = to_robot | from_robot; args
#   in order, each {name, count (values, default 1), scale (raw = round(value_SI * scale), default 1), unit (of the
#   raw value, informative), none (raw value meaning "no reading", decoded as +inf), range ([low, high] in SI
#   units: the values the robot can plausibly send; with no checksum on the line, a frame with a word outside is
#   taken for a truncated or corrupted one and dropped, counted), pack (values per word, 15 // pack bits each)}.
# variables.<name>: {address, size (words), scale, unit}: read and written with GET/SET_VARIABLES (the program's
#   own variables have addresses only its compiler knows, so the bridge uses events instead).
# constants: named integers the program is compiled with (AESL <constant>).
# sounds: SoundCall.sound_name -> index sent as play_call.sound. behaviors: robot_state.behavior code -> name.
node_id: 1

events:
  set_speed:
    id: 0
    direction: to_robot
    description: wheel speed targets; the program stops the wheels when none came for WATCHDOG_MS
    args:
      - {name: left, scale: 1000, unit: mm/s}
      - {name: right, scale: 1000, unit: mm/s}
  set_leds:
    id: 1
    direction: to_robot
    description: colours of one LED ring (sent once per ring), intensity applied; the program blinks and turns it
    args:
      - {name: ring}
      - {name: blink_period, scale: 1000, unit: ms}
      - {name: rotation, scale: 1000, unit: mrev/s}
      - {name: rgb, count: 72, scale: 31, pack: 3, unit: 1/31}
  set_speed_limit:
    id: 2
    direction: to_robot
    description: the program's own cap on each wheel's speed
    args:
      - {name: limit, scale: 1000, unit: mm/s}
  play_call:
    id: 3
    direction: to_robot
    args:
      - {name: sound}
      - {name: frequency, unit: Hz}
      - {name: duration, scale: 1000, unit: ms}
      - {name: repetition_rate, scale: 100, unit: cHz}
      - {name: repetitions}
      - {name: volume, scale: 100, unit: percent}
  stop_call:
    id: 4
    direction: to_robot
    args: []
  battery:
    id: 5
    direction: from_robot
    args:
      - {name: voltage, scale: 1000, unit: mV, range: [1, 15]}
      - {name: percentage, scale: 1000, unit: permille, range: [0, 1]}
  proximity:
    id: 6
    direction: from_robot
    description: 24 IR ranges, sensor 0 forward, counter-clockwise
    args:
      - {name: ranges, count: 24, scale: 1000, unit: mm, none: -1, range: [0, 2]}
  robot_state:
    id: 7
    direction: from_robot
    args:
      - {name: behavior, range: [0, 255]}
      - {name: motors_enabled, range: [0, 1]}
      - {name: left, scale: 1000, unit: mm/s, range: [-1, 1]}
      - {name: right, scale: 1000, unit: mm/s, range: [-1, 1]}
  heartbeat:
    id: 8
    direction: from_robot
    description: every HEARTBEAT_MS, whatever else the robot says; the bridge's link_timeout_s watches it
    args:
      - {name: count, range: [-32768, 32767]}
      - {name: speed_limit, scale: 1000, unit: mm/s, range: [0, 1]}
      - {name: watchdog_stops, range: [0, 32767]}

variables: {}

constants:
  WATCHDOG_MS: 1000     # no set_speed for this long: the program stops the wheels (behaviour "stopped")
  HEARTBEAT_MS: 200     # period of `heartbeat` (the bridge's link_timeout_s must be several of these)
  TICK_MS: 50           # the program's clock: watchdog, heartbeat, blink and rotation steps
  STATE_TICKS: 2        # robot_state every 2 ticks (10 Hz), battery every BATTERY_TICKS
  BATTERY_TICKS: 20
  RING_COUNT: 3
  LEDS_PER_RING: 24
  SPEED_LIMIT_MMPS: 300 # the program's cap until the bridge sets one

sounds: [maternal, imprinting, alarm, pleasure]
behaviors: [idle, remote, stopped, low_battery]
