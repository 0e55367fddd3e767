"""rclpy helpers shared by the nodes: QoS profiles, parameters, diagnostics, transform listening and the
transform-waiting message filter, the any-durability goal subscription, message conversions of the map and
gaze loop, main()."""
