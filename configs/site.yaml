# Framewright site configuration: the embedded default (no hardware, no network).
# Every key is documented in appliance/config.py and the subsystems' settings.py.
site_name: Framewright demo cell
design: designs/reference-frame.dxf
camera:
  type: sim
  setting: indoor
  clutter: true
  people: true
  seed: 0
  # a crew member comes to the south edge at frame 30, leaning in over cobot_1's way to the
  # south stack, and leaves at frame 45: cobot_1 waits (plan "waiting"), cobot_2 works on
  visits: [{arrive: 30, leave: 45, at_in: [100.0, 5.0], side: south}]
team:
  robots:  # where each base stands (design inches): each robot's workspace and reach
    - {name: cobot_1, payload_kg: 11.0, station_in: [60.0, -30.0], side: south}
    - {name: cobot_2, payload_kg: 11.0, station_in: [180.0, 127.0], side: north}
# Two Universal Robots controller emulators (own processes, loopback) instead of the virtual cobots:
# execution: {driver: ur, ur: {twins: true, speed_l: 1.5, speed_j: 2.0}}
# Two CANopen (CiA 402) robots instead of virtual ones, answered by slave-node twins in their
# own processes over a CAN bridge on 127.0.0.1 (no hardware); uncomment this one line:
# execution: {driver: canopen, canopen: {twins: true}}
# The fleet link (off by default; `framewright provision --fleet-broker HOST` turns it on):
# fleet:
#   enabled: true
#   cell: table2                       # site id defaults to site_name
#   broker: {host: broker.plant.local, port: 8883}   # TLS files from /etc/framewright/fleet/
