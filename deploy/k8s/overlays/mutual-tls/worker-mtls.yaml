# The workers' client certificate and key, from the Secret erpo-worker-tls.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-cert
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: /etc/erpo/worker-tls/tls.crt
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-key
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: /etc/erpo/worker-tls/tls.key
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: worker-tls
    mountPath: /etc/erpo/worker-tls
    readOnly: true
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: worker-tls
    secret:
      secretName: erpo-worker-tls
      defaultMode: 0440
      items:
        - key: tls.crt
          path: tls.crt
        - key: tls.key
          path: tls.key
