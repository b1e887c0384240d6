# TLS between the workers (and clients) and the coordinator, on top of the base's tokens:
#   kubectl apply -k deploy/k8s/overlays/tls -n NAMESPACE
# Secrets (docs/KUBERNETES.md, "Secrets"): erpo-coordinator-tls (kubernetes.io/tls, the
# coordinator's certificate for the name erpo-coordinator) and erpo-ca (ca.crt, its CA).
# The kubelet's native gRPC probe speaks plaintext only (TLS for it is KEP-4939, alpha in
# Kubernetes 1.37 behind the GRPCContainerProbeTLS gate), so here the probes are TCP probes of
# the same port: they see the listening socket, not the health service's answer.
# JSON patches (patchesJson6902) and `bases:` because Debian 12's kubectl 1.20 (kustomize
# v2.0.3) knows no `patches:`; newer kubectl print deprecation warnings for both.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
bases:
  - ../../base
patchesJson6902:
  - target:
      group: apps
      version: v1
      kind: StatefulSet
      name: erpo-coordinator
    path: coordinator-tls.yaml
  - target:
      group: apps
      version: v1
      kind: Deployment
      name: erpo-worker
    path: worker-tls.yaml
