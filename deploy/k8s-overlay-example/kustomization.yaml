# An overlay for a real cluster: `kubectl apply -k deploy/k8s-overlay-example` once the
# image digest and the three secret files are yours. The image is pinned by digest (what
# `docker push` prints, or `docker inspect --format '{{index .RepoDigests 0}}' IMAGE`), so
# every pod runs the same build — hosts must run the coordinator's build to join.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../k8s
images:
  - name: praxis
    newName: registry.example/praxis
    digest: sha256:0000000000000000000000000000000000000000000000000000000000000000
# token.txt: the admin token; host-token.txt: the hosts' credential; hosts.txt: the line
# `* <the host token>`. Each at least 16 printable characters, none the other.
secretGenerator:
  - name: praxis-token
    behavior: replace
    files:
      - token=token.txt
      - host-token=host-token.txt
      - hosts=hosts.txt
