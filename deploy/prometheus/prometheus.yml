# Prometheus scrape job for fovcam consoles: GET /metrics on each `fovcam server`.
# /metrics needs a token like every read route; give Prometheus a *viewer* token (read-only),
# e.g. a {"role": "viewer", "name": "prometheus"} entry of the tokens file, stored in
# /etc/prometheus/fovcam-viewer-token (mode 0640, owner prometheus).
global:
  scrape_interval: 5s   # the console's rates are over 2 s windows; counters are cumulative

rule_files:
  - /etc/prometheus/fovcam-alerts.yml   # deploy/prometheus/alerts.yml

scrape_configs:
  # through the reverse proxy (deploy/caddy/Caddyfile): HTTPS from another host
  - job_name: fovcam-console
    metrics_path: /metrics
    scheme: https
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/fovcam-viewer-token
    static_configs:
      - targets: ["console.fovcam.lan:443"]
        labels: { system: sim }

  # Prometheus on the console host itself: plain HTTP to the loopback listener
  - job_name: fovcam-console-local
    metrics_path: /metrics
    scheme: http
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/fovcam-viewer-token
    static_configs:
      - targets: ["127.0.0.1:8000"]
        labels: { system: sim }
