# Scales the workers on CPU (the default; the pending-shards alternative, which needs the
# coordinator's Prometheus metrics, is ../hpa-pending-shards.example.yaml and not applied).
# Utilization is relative to the worker's CPU request (2 cores, worker.yaml). A worker with
# leases keeps its slots busy; an idle one uses next to nothing, so the count follows the work.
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
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    # A worker leaving drains (it finishes its leases), so going down slowly wastes little.
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
