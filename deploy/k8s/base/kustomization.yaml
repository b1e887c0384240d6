# The erpo base: coordinator (StatefulSet of one, PVC, Services), workers (Deployment, HPA),
# bearer tokens from the Secret erpo-tokens, plaintext gRPC inside the cluster so the kubelet's
# native gRPC probes work. ../overlays/tls and ../overlays/mutual-tls add TLS. Rendered with
# Debian 12's kubectl 1.20 (kustomize v2.0.3) as well as newer ones: docs/KUBERNETES.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - coordinator.yaml
  - worker.yaml
  - hpa.yaml
# The image built from deploy/Containerfile; point newName at your registry.
images:
  - name: erpo
    newName: erpo
    newTag: "0.1.0"
