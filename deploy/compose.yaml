# One-host deployment: zenohd + controller (simulator) + console server.
#   cd deploy && ./make-certs.sh (see README.md "TLS certificates") && docker compose up -d
# Every link is mutual TLS with one certificate per role; zenohd's ACL gives each its role's rights
# by the certificate's common name (controller/bus/rights.py). The controller shares zenohd's
# network namespace and connects over loopback TLS; the server connects like any remote console.
name: fovcam

services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/fovcam/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/fovcam/router.json5:ro
      - ./certs:/etc/fovcam/certs:ro
    networks:
      fovcam:
        aliases: [robot-pc]
    ports:
      - "7448:7448"   # mutual TLS, the only listener: servers, viewers, twins on other hosts
    restart: unless-stopped

  controller:
    build:
      context: ..
      dockerfile: Dockerfile
    image: fovcam:0.1.0
    command: ["controller", "--sim", "--zenoh-config", "/etc/fovcam/robot-pc.json5"]
    network_mode: "service:zenohd"
    depends_on: [zenohd]
    environment:
      FOVCAM_RUNS_DIR: /var/lib/fovcam/runs
    volumes:
      - ./zenoh/robot-pc.json5:/etc/fovcam/robot-pc.json5:ro
      - ./certs/ca.pem:/etc/fovcam/certs/ca.pem:ro
      - ./certs/controller.pem:/etc/fovcam/certs/controller.pem:ro
      - ./certs/controller-key.pem:/etc/fovcam/certs/controller-key.pem:ro
      - runs:/var/lib/fovcam/runs
    healthcheck:
      test: ["CMD", "fovcam", "health", "--zenoh-config", "/etc/fovcam/robot-pc.json5", "--timeout", "3"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 60s
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 10s

  server:
    image: fovcam:0.1.0
    command: ["server", "--zenoh-config", "/etc/fovcam/console-pc.json5", "--host", "0.0.0.0", "--port", "8000"]
    depends_on:
      controller:
        condition: service_healthy
    environment:
      FOVCAM_TOKENS_FILE: /run/secrets/fovcam_tokens
    secrets: [fovcam_tokens]
    volumes:
      - ./zenoh/console-pc.json5:/etc/fovcam/console-pc.json5:ro
      - ./certs/ca.pem:/etc/fovcam/certs/ca.pem:ro
      - ./certs/console.pem:/etc/fovcam/certs/console.pem:ro
      - ./certs/console-key.pem:/etc/fovcam/certs/console-key.pem:ro
    networks: [fovcam]
    ports:
      - "127.0.0.1:8000:8000"   # only the reverse proxy (Caddy) on this host talks to it
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=3).status != 200)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s
    restart: unless-stopped

networks:
  fovcam: {}

volumes:
  runs: {}

secrets:
  fovcam_tokens:
    file: ./secrets/tokens.json
