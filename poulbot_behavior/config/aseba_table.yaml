# The PoulBot firmware's ASEBA events and variables, as the robot bridge uses them (poulbot.robot.aseba_table).
# The firmware's layout is not public: keep this file in step with the Aseba script on the robot.
#
# events.<name>: id = the user event type (0..32767); direction = to_robot | from_robot; args in order, each
#   {name, count (int16 words, default 1), scale (raw = round(value_SI * scale), default 1), unit (of the raw
#   value, informative), none (raw value meaning "no reading", decoded as +inf), range ([low, high] in SI units:
#   the values the robot can plausibly send; with no checksum on the line, a frame with a word outside is taken
#   for a truncated or corrupted one and dropped, counted)}.
# variables.<name>: {address, size (words), scale, unit}: read and written with GET/SET_VARIABLES.
# sounds: SoundCall.sound_name -> index sent as play_call.sound. behaviors: robot_state.behavior code -> name.
node_id: 1

events:
  set_speed:
    id: 0
    direction: to_robot
    description: wheel speed targets
    args:
      - {name: left, scale: 1000, unit: mm/s}
      - {name: right, scale: 1000, unit: mm/s}
  set_leds:
    id: 1
    direction: to_robot
    description: colours of one LED ring (sent once per ring), intensity already applied
    args:
      - {name: ring}
      - {name: blink_period, scale: 1000, unit: ms}
      - {name: rgb, count: 72, scale: 100, unit: percent}
  play_call:
    id: 2
    direction: to_robot
    args:
      - {name: sound}
      - {name: frequency, unit: Hz}
      - {name: duration, scale: 1000, unit: ms}
      - {name: repetition_rate, scale: 100, unit: cHz}
      - {name: repetitions}
      - {name: volume, scale: 100, unit: percent}
  stop_call:
    id: 3
    direction: to_robot
    args: []
  battery:
    id: 16
    direction: from_robot
    args:
      - {name: voltage, scale: 1000, unit: mV, range: [1, 15]}
      - {name: percentage, scale: 1000, unit: permille, range: [0, 1]}
  proximity:
    id: 17
    direction: from_robot
    description: 24 IR ranges, sensor 0 forward, counter-clockwise
    args:
      - {name: ranges, count: 24, scale: 1000, unit: mm, none: -1, range: [0, 2]}
  robot_state:
    id: 18
    direction: from_robot
    args:
      - {name: behavior, range: [0, 255]}
      - {name: motors_enabled, range: [0, 1]}
      - {name: left, scale: 1000, unit: mm/s, range: [-1, 1]}
      - {name: right, scale: 1000, unit: mm/s, range: [-1, 1]}

variables:
  speed_limit:
    address: 2
    size: 1
    scale: 1000
    unit: mm/s

sounds: [maternal, imprinting, alarm, pleasure]
behaviors: [idle, remote, stopped, low_battery]
