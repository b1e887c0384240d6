# EXAMPLE, NOT APPLIED: no kustomization includes this file, since it needs what deploy/k8s
# does not install.
#
# Scales the workers on the coordinator's backlog (shards waiting for a worker) as well as on
# CPU. It needs:
#   1. the coordinator's Prometheus gauge erpo_shards_pending (docs/METRICS.md): served by
#      `erpo-coordinator --metrics-listen 0.0.0.0:9431`, as base/coordinator.yaml runs it, on
#      the erpo-coordinator Service's port `metrics`;
#   2. Prometheus scraping it with the label `service` (e.g. a ServiceMonitor on the
#      erpo-coordinator Service's port `metrics`, or endpoints discovery);
#   3. prometheus-adapter serving it through the custom metrics API, with a rule such as
#        rules:
#          - seriesQuery: 'erpo_shards_pending{namespace!="",service!=""}'
#            resources:
#              overrides:
#                namespace: {resource: namespace}
#                service: {resource: service}
#            name: {as: erpo_shards_pending}
#            metricsQuery: 'max(max_over_time(<<.Series>>{<<.LabelMatchers>>}[1m])) by (<<.GroupBy>>)'
#      (max over a minute: the gauge dips to 0 between iterations).
# Then apply this in place of base/hpa.yaml (same name, it replaces the CPU-only one):
#   kubectl apply -n NAMESPACE -f deploy/k8s/hpa-pending-shards.example.yaml
# An Object metric with an AverageValue target divides the coordinator's one figure by the
# number of workers: the HPA aims at about 8 pending shards per worker (4 leases queued per
# slot, 2 slots a worker), and CPU still counts (the HPA takes the larger of the two).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: erpo-worker
  labels:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: erpo-worker
  minReplicas: 1
  maxReplicas: 16
  metrics:
    - type: Object
      object:
        describedObject:
          apiVersion: v1
          kind: Service
          name: erpo-coordinator
        metric:
          name: erpo_shards_pending
        target:
          type: AverageValue
          averageValue: "8"
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
