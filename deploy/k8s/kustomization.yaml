# The Praxis kustomize base: `kubectl apply -k deploy/k8s` (README, "Deploying on
# Kubernetes"). Overlays set the image, the token, the spec and the host count.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: praxis
# commonLabels, not labels: Debian's kubectl (kubernetes-client, kustomize 2) reads only
# this form; newer kubectl reads both (with a deprecation note).
commonLabels:
  app.kubernetes.io/part-of: praxis
resources:
  - namespace.yaml
  - coordinator.yaml
  - actor-hosts.yaml
images:
  - name: praxis
    newName: praxis
    newTag: latest
configMapGenerator:
  - name: praxis-spec
    files:
      - spec.toml
# The coordinator refuses this placeholder at start: an overlay must replace it, e.g.
#   secretGenerator: [{name: praxis-token, behavior: replace, files: [token=token.txt]}]
secretGenerator:
  - name: praxis-token
    literals:
      - token=change-me-before-deploying-praxis
