# zenohd and arph in containers on one host (`docker compose -f deploy/compose.yaml up`):
# the router from the eclipse/zenoh image with robot.json5, the swarm joining it, and joint5's agent
# as its own container, as it would run on another host. `docker compose ... run --rm arph status
# --connect tcp/zenohd:7447` asks the swarm.
services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/arph/zenohd.json5"]
    volumes:
      - ./zenohd/robot.json5:/etc/arph/zenohd.json5:ro
    ports:
      - "127.0.0.1:7447:7447"
  arph:
    build: { context: .., dockerfile: deploy/Dockerfile }
    image: arph
    command: ["up", "--headless", "--connect", "tcp/zenohd:7447", "--swarm", "default", "--except", "joint5"]
    depends_on: [zenohd]
    restart: on-failure
  joint5:
    image: arph
    command: ["agent", "joint5", "--connect", "tcp/zenohd:7447", "--swarm", "default"]
    depends_on: [arph]
    restart: always
