# Mutual TLS on top of ../tls: the coordinator requires a client certificate signed by the CA
# in erpo-ca from every worker and client; workers present the one in the Secret
# erpo-worker-tls (kubernetes.io/tls). Probes stay TCP probes: the kubelet has no client
# certificate, so even a TLS gRPC probe would be refused.
#   kubectl apply -k deploy/k8s/overlays/mutual-tls -n NAMESPACE
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
bases:
  - ../tls
patchesJson6902:
  - target:
      group: apps
      version: v1
      kind: StatefulSet
      name: erpo-coordinator
    path: coordinator-mtls.yaml
  - target:
      group: apps
      version: v1
      kind: Deployment
      name: erpo-worker
    path: worker-mtls.yaml
