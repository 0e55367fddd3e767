"""rclpy helpers shared by the nodes: QoS profiles, parameters, diagnostics, transform listening, main()."""
