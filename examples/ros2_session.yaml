# A live session on a ROS 2 graph, no ROS installation needed (extra ros2). Try it with no tracker:
#   hdtfusion demo --duration 120 --mcap demo.mcap --no-plots
#   hdtfusion live --config examples/ros2_session.yaml &
#   hdtfusion ros2 play demo.mcap --topic /markerless/skeleton --topic /xsens/skeleton
#   hdtfusion ros2 echo /tf --count 5          # or, on a ROS 2 machine of the domain: ros2 topic echo /tf
# With the Azure Kinect ROS driver, read its bodies instead:
#   - {kind: ros2, topic: /body_tracking_data, type: visualization_msgs/msg/MarkerArray, system: kinect}
session:
  duration: 600
  status: true
  ros2:
    domain_id: 0
    scope: machine          # loopback only; network to reach other hosts (see docs/ros2.md)
    publish: [tf, aligned_skeleton, indicators, diagnostics]
    static_transforms:      # the camera in the room (the demo's), latched on /tf_static
      - {parent: world, child: depth_camera_link, translation: [3.2, -3.5, 2.4], rotation: [-0.8192, 0.0, 0.0, 0.5736]}
sources:
  - {kind: ros2, topic: /markerless/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, system: kinect, role: reference}
  - {kind: ros2, topic: /xsens/skeleton, type: hiros_skeleton_msgs/msg/StampedSkeleton, role: moving}
