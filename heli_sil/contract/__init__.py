"""The graph's contract (no rclpy): topics, types, QoS, nodes, the plant's command rules."""
