# The coordinator serves TLS with the certificate and key of the Secret erpo-coordinator-tls.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-cert
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: /etc/erpo/tls/tls.crt
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-key
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: /etc/erpo/tls/tls.key
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: tls
    mountPath: /etc/erpo/tls
    readOnly: true
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: tls
    secret:
      secretName: erpo-coordinator-tls
      defaultMode: 0440
      items:
        - key: tls.crt
          path: tls.crt
        - key: tls.key
          path: tls.key
# TCP probes of the gRPC port in place of the plaintext gRPC ones (see kustomization.yaml).
- op: replace
  path: /spec/template/spec/containers/0/startupProbe
  value:
    tcpSocket:
      port: 7431
    periodSeconds: 5
    timeoutSeconds: 3
    failureThreshold: 60
- op: replace
  path: /spec/template/spec/containers/0/readinessProbe
  value:
    tcpSocket:
      port: 7431
    periodSeconds: 5
    timeoutSeconds: 3
    failureThreshold: 2
- op: replace
  path: /spec/template/spec/containers/0/livenessProbe
  value:
    tcpSocket:
      port: 7431
    periodSeconds: 10
    timeoutSeconds: 5
    failureThreshold: 6
