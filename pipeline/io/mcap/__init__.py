"""MCAP runs (json, protobuf, ROS 2 cdr): ``TOPIC:FIELD`` sources, reader and writer."""
