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
  - network-policy.yaml
images:
  - name: praxis
    newName: praxis
    newTag: latest
configMapGenerator:
  - name: praxis-spec
    files:
      - spec.toml
# The coordinator refuses these placeholders at start: an overlay replaces them (see
# deploy/k8s-overlay-example). `token` is the admin token (the whole control API); `host-token` is
# the actor hosts' fleet credential, which can only join runs, and `hosts` the
# coordinator's list of host credentials (`* <host-token>`).
secretGenerator:
  - name: praxis-token
    literals:
      - token=change-me-before-deploying-praxis
      - host-token=change-me-host-credential-praxis
      - hosts=* change-me-host-credential-praxis
  # The coordinator's TLS certificate and key, and the CA hosts and clients verify it with.
  # These placeholders are no PEM, so a coordinator of the base alone does not start: an
  # overlay supplies the files (deploy/k8s-overlay-example shows the openssl lines; a
  # cert-manager Certificate writes the same three keys).
  - name: praxis-tls
    literals:
      - tls.crt=change-me-tls-certificate
      - tls.key=change-me-tls-key
      - ca.crt=change-me-tls-ca
