# `kubectl kustomize deploy/k8s` / `kubectl apply -k deploy/k8s -n NAMESPACE`: the base as it is
# (bearer tokens, plaintext gRPC in the cluster, native gRPC probes). The base lives in base/ so
# that overlays/ can build on it: kustomize refuses a base that contains its overlay.
# `bases:` rather than a directory under `resources:`, because Debian 12's kubectl 1.20
# (kustomize v2.0.3) reads only files there; newer kubectl print a deprecation warning for it.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
bases:
  - base
