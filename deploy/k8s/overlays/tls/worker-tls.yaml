# Workers connect with TLS, trusting the CA in the Secret erpo-ca (key ca.crt). They dial
# erpo-coordinator:7431, so the coordinator's certificate must name erpo-coordinator.
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-ca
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
