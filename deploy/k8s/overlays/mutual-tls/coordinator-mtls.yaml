# Client certificates must be signed by the CA of the Secret erpo-ca.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-client-ca
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: /etc/erpo/ca/ca.crt
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: ca
    mountPath: /etc/erpo/ca
    readOnly: true
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: ca
    secret:
      secretName: erpo-ca
      defaultMode: 0440
      items:
        - key: ca.crt
          path: ca.crt
