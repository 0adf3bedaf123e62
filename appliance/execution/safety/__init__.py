"""The box's supplementary safety functions, in one place (not safety-rated; docs/safety.md).

- settings.py: every parameter of the site configuration (`execution.safety`), with sources.
- monitor.py: holds robots on their drivers' own status events (a fault, a lost link, a
  stop), holds every partner of a co-lift at once, keeps the stops for the page and takes
  the crew's PIN-checked acknowledgements (audited).
- comotion.py: a joint motion of a coalition: every end on one shared time base, one
  barrier per segment (lower together to the stock or the place, leave the stock together).
- ssm.py: speed and separation monitoring in the form of ISO/TS 15066 from the camera's
  person detection: reduced speed inside the protective separation distance, a stop inside
  the minimum distance, resume after the person has been clear for a stated time.
- supervision.py: motion timeouts from distance and speed, "reached" with orientation.

They act on robots only through the CobotDriver interface (hold, set_speed, acknowledge).
"""
