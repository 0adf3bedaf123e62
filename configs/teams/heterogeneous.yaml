# The paper's Heterogeneous Team (Sec. V-B): one 15.0 kg cobot and one 6.0 kg cobot.
name: heterogeneous
robots:
  - {name: cobot_1, payload_kg: 15.0, station_in: [60.0, -30.0], side: south, reach_in: null, can_node_id: 1}
  - {name: cobot_2, payload_kg: 6.0, station_in: [180.0, 127.0], side: north, reach_in: null, can_node_id: 2}
zones:
  west: [0.0, 0.0, 120.0, 97.125]
  east: [120.0, 0.0, 240.0, 97.125]
