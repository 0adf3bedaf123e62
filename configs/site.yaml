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
