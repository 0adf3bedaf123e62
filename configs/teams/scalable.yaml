# The paper's Scalable Team (Sec. V-B): three cobots of 9.0 kg payload.
name: scalable
robots:
  - {name: cobot_1, payload_kg: 9.0, station_in: [40.0, -30.0], side: south, reach_in: null, can_node_id: 1}
  - {name: cobot_2, payload_kg: 9.0, station_in: [120.0, 127.0], side: north, reach_in: null, can_node_id: 2}
  - {name: cobot_3, payload_kg: 9.0, station_in: [200.0, -30.0], side: south, reach_in: null, can_node_id: 3}
zones:
  west: [0.0, 0.0, 80.0, 97.125]
  middle: [80.0, 0.0, 160.0, 97.125]
  east: [160.0, 0.0, 240.0, 97.125]
