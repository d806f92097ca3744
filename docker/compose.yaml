# The node beside a ROS 2 Jazzy peer that prints what it publishes.
#   docker compose -f docker/compose.yaml up --build
# Both services share a private bridge network, so DDS discovery stays among these containers.
# To feed the node, mount a bag and run the replay profile:
#   BAG=/path/to/bag docker compose -f docker/compose.yaml --profile replay up --build
services:
  dagdiff:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: dagdiff
    environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
    networks: [dds]
    restart: unless-stopped
    stop_signal: SIGTERM
  echo:
    build: {context: .., dockerfile: docker/ros2.Dockerfile}
    environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
    networks: [dds]
    depends_on: [dagdiff]
  replay:
    image: dagdiff
    profiles: [replay]
    command: ["replay", "/bag", "--loop", "--delay", "2"]
    volumes: ["${BAG:-./bag}:/bag:ro"]
    environment: {ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"}
    networks: [dds]
    depends_on: [dagdiff]
networks:
  dds: {driver: bridge}
