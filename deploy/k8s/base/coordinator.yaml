# The coordinator: one pod of a StatefulSet, its state directory (the SQLite job store and
# the uploaded tables) on a PersistentVolumeClaim, and the Service the workers and clients dial.
# Why each figure is what it is: docs/KUBERNETES.md.
apiVersion: v1
kind: Service
metadata:
  name: erpo-coordinator
  labels:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: coordinator
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 7431
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
    # Prometheus metrics (docs/METRICS.md): a ServiceMonitor or endpoints discovery on this port
    # gives the series a `service` label, which the pending-shards HPA example needs.
    - name: metrics
      port: 9431
      targetPort: metrics
      protocol: TCP
      appProtocol: http
---
# The StatefulSet's governing Service (headless): gives the pod its stable DNS name
# erpo-coordinator-0.erpo-coordinator-headless. Workers and clients use erpo-coordinator.
apiVersion: v1
kind: Service
metadata:
  name: erpo-coordinator-headless
  labels:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: coordinator
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 7431
      targetPort: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: erpo-coordinator
  labels:
    app.kubernetes.io/name: erpo
    app.kubernetes.io/component: coordinator
spec:
  # Exactly one: the job store is one SQLite database with a single writer, and the coordinator
  # holds an exclusive lock on DIR/coordinator.lock. A second replica would have its own empty
  # volume and its own jobs, and the Service would split clients and workers between the two.
  replicas: 1
  serviceName: erpo-coordinator-headless
  podManagementPolicy: OrderedReady
  updateStrategy:
    type: RollingUpdate
  selector:
    matchLabels:
      app.kubernetes.io/name: erpo
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: erpo
        app.kubernetes.io/component: coordinator
      # For a Prometheus that discovers pods by these (the kubernetes_sd convention).
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9431"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: the coordinator stops its jobs (they resume from their last committed
      # iteration at the next start) and gives open streams 5 s (server/coordinator_main.cc)
      # before it cancels them; a job thread inside an exact evaluation or a submission being
      # parsed finishes that step first. 30 s covers both with margin; past it, SIGKILL loses
      # nothing acknowledged (every iteration is committed before it is announced).
      terminationGracePeriodSeconds: 30
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: erpo-coordinator
          image: erpo
          imagePullPolicy: IfNotPresent
          command: ["erpo-coordinator"]
          args:
            - --listen
            - 0.0.0.0:7431
            - --state-dir
            - /var/lib/erpo
            # Uploaded tables are kept in the store on the volume below: the quota (the
            # default, 4 GiB) must fit in the claim's 10Gi with the jobs' records.
            - --upload-quota
            - "4294967296"
            - --client-token-file
            - /etc/erpo/tokens/client-token
            - --worker-token-file
            - /etc/erpo/tokens/worker-token
            # Prometheus text format at :9431/metrics, plaintext and without a token (the
            # gRPC port's TLS and tokens do not cover it): docs/METRICS.md.
            - --metrics-listen
            - 0.0.0.0:9431
          env:
            - name: TMPDIR  # SQLite's temporary files; the root filesystem is read-only
              value: /tmp
          ports:
            - name: grpc
              containerPort: 7431
              protocol: TCP
            - name: metrics
              containerPort: 9431
              protocol: TCP
          # Native gRPC probes (Kubernetes 1.24 or later; GA in 1.27) on grpc.health.v1: the
          # coordinator enables gRPC's default health service, which answers SERVING for the
          # overall service "" while the server runs (no per-service names are registered).
          # Startup: opening the store resumes every running job before the port opens.
          startupProbe:
            grpc:
              port: 7431
              service: ""
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 7431
              service: ""
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 7431
              service: ""
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          # Memory from measurements (docs/KUBERNETES.md, "Resources"): peak 530 MB with one
          # 10^6-state job; 52 MiB under the soak's many small jobs; ended jobs kept in memory
          # are capped at 512 MiB. The limit leaves room for a second large job.
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: state
              mountPath: /var/lib/erpo
            - name: tokens
              mountPath: /etc/erpo/tokens
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        # kubectl create secret generic erpo-tokens --from-file=client-token=... --from-file=worker-token=...
        - name: tokens
          secret:
            secretName: erpo-tokens
            defaultMode: 0440
            items:
              - key: client-token
                path: client-token
              - key: worker-token
                path: worker-token
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
  volumeClaimTemplates:
    - metadata:
        name: state
        labels:
          app.kubernetes.io/name: erpo
          app.kubernetes.io/component: coordinator
      spec:
        # A block-backed volume (SQLite in WAL mode needs working locks and shared memory:
        # not NFS). The cluster's default StorageClass unless an overlay names one.
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
