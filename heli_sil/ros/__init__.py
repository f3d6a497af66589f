"""ROS glue and the node shells: rclpy lives here (and in the node packages), nowhere else."""
