# The paper's Homogeneous Team (Sec. V-B): two cobots of 11.0 kg payload.
# Feasibility in the paper's case study is payload only, so reach is unlimited (null);
# set reach_in (inches from station_in) to restrict which part of the table a robot reaches.
name: homogeneous
robots:
  - {name: cobot_1, payload_kg: 11.0, station_in: [60.0, -30.0], side: south, reach_in: null, can_node_id: 1}
  - {name: cobot_2, payload_kg: 11.0, station_in: [180.0, 127.0], side: north, reach_in: null, can_node_id: 2}
zones:
  west: [0.0, 0.0, 120.0, 97.125]
  east: [120.0, 0.0, 240.0, 97.125]
