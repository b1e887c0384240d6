# The workers: a Deployment of stateless pods that connect out to the coordinator's Service.
# No replicas field: the HorizontalPodAutoscaler (hpa.yaml) owns the count, and a fixed one here
# would reset it on every apply. Why each figure is what it is: docs/KUBERNETES.md.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: erpo-worker
  labels:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: worker
spec:
  revisionHistoryLimit: 3
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 25%
      maxUnavailable: 25%
  selector:
    matchLabels:
      app.kubernetes.io/name: erpo
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: erpo
        app.kubernetes.io/component: worker
      # For a Prometheus that discovers pods by these (the kubernetes_sd convention): each
      # worker is a target of its own (busy fraction, shards served: docs/METRICS.md).
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9432"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: the worker sends Drain, stops taking leases, finishes the ones it holds (at
      # most four a slot) and exits. Measured shards take milliseconds to a few seconds; 60 s
      # covers a full queue with margin. Past it SIGKILL only costs work: the coordinator
      # offers the unfinished leases again as soon as the stream breaks.
      terminationGracePeriodSeconds: 60
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: erpo-worker
          image: erpo
          imagePullPolicy: IfNotPresent
          command: ["erpo-worker"]
          # The worker's name defaults to host:pid, here the pod's name and 1.
          args:
            - --coordinator
            - erpo-coordinator:7431
            - --threads
            - $(ERPO_THREADS)
            - --token-file
            - /etc/erpo/tokens/worker-token
            # Prometheus text format at :9432/metrics (plaintext, no token): docs/METRICS.md.
            - --metrics-listen
            - 0.0.0.0:9432
          env:
            # One sampling slot per CPU of the limit (rounded up). Without it the worker would
            # take the node's core count, whatever the pod's CPU limit.
            - name: ERPO_THREADS
              valueFrom:
                resourceFieldRef:
                  containerName: erpo-worker
                  resource: limits.cpu
                  divisor: "1"
          ports:
            - name: metrics
              containerPort: 9432
              protocol: TCP
          # No probes: the worker's only port is its metrics endpoint, whose HTTP threads answer
          # whatever its sampling does, and it has no health command. A worker that cannot
          # reach the coordinator retries with backoff (that is not a reason to restart it);
          # one with an unreadable token or certificate file exits, and the pod restarts; a
          # stuck one loses its leases to the coordinator's lease deadline. No Service routes
          # to workers, so readiness would gate nothing.
          # Memory from measurements (docs/KUBERNETES.md, "Resources"): peak 300 MB with two
          # threads on a 10^6-state job; the worker keeps up to about 2 GiB of job tables
          # before it forgets the least recently used job (worker/job_table_cache.h).
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 3Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tokens
              mountPath: /etc/erpo/tokens
              readOnly: true
      volumes:
        # Only the worker token: a worker must not hold the clients' token.
        - name: tokens
          secret:
            secretName: erpo-tokens
            defaultMode: 0440
            items:
              - key: worker-token
                path: worker-token
