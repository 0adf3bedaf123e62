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
team:
  robots:
    - {name: cobot_1, payload_kg: 11.0}
    - {name: cobot_2, payload_kg: 11.0}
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
