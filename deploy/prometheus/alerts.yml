# Alert rules on the console's /metrics (see deploy/README.md "Health and metrics").
groups:
  - name: fovcam
    rules:
      - alert: FovcamControllerOffline
        expr: fovcam_controller_online == 0
        for: 5s
        labels: { severity: page }
        annotations:
          summary: "controller liveliness token gone ({{ $labels.instance }})"
      - alert: FovcamStateStale
        expr: fovcam_controller_state_age_seconds > 0.5
        for: 10s
        labels: { severity: warning }
        annotations:
          summary: "no controller state for > 0.5 s ({{ $labels.instance }})"
      - alert: FovcamLoopOverruns
        expr: rate(fovcam_loop_overruns_total[1m]) > 0.01 * rate(fovcam_loop_ticks_total[1m])
        for: 1m
        labels: { severity: warning }
        annotations:
          summary: "control loop misses > 1 % of its deadlines"
      - alert: FovcamQpFailures
        expr: increase(fovcam_qp_failures_total[1m]) > 0
        labels: { severity: warning }
        annotations:
          summary: "QP failures: zero velocity was commanded instead"
      - alert: FovcamEventsLost
        expr: increase(fovcam_events_lost_total[5m]) > 0
        labels: { severity: warning }
        annotations:
          summary: "controller events missing by sequence number on the bus"
