# A ROS 2 Jazzy peer: builds the dagdiff_msgs interface package (msg/) with colcon and echoes
# /dual_grasps through Cyclone DDS (the RMW this project checked RustDDS against).
FROM ros:jazzy-ros-base
RUN apt-get update \
 && apt-get install -y --no-install-recommends ros-jazzy-rmw-cyclonedds-cpp \
 && rm -rf /var/lib/apt/lists/*
COPY msg /ws/src/dagdiff_msgs
RUN . /opt/ros/jazzy/setup.sh && cd /ws && colcon build --packages-select dagdiff_msgs
ENV RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
CMD ["bash", "-c", ". /ws/install/setup.bash && ros2 topic echo /dual_grasps dagdiff_msgs/msg/DualGraspArray"]
