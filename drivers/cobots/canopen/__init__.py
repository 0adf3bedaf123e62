"""CANopen CiA 402 cobots: the driver, the shipped EDS files, a slave-node twin and a bus bridge."""
