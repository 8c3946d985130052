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
# The coordinator's TLS: a CA, and a certificate for the names hosts and clients dial
# (the StatefulSet pod's, and 127.0.0.1 for `kubectl exec`), made with openssl:
#   openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 365 \
#     -subj /CN=praxis-ca -keyout ca.key -out ca.crt
#   openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj /CN=praxis-coordinator \
#     -keyout tls.key -out tls.csr
#   openssl x509 -req -in tls.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 365 -out tls.crt \
#     -extfile <(printf 'subjectAltName=DNS:praxis-coordinator-0.praxis-coordinator,DNS:praxis-coordinator-0.praxis-coordinator.praxis.svc,IP:127.0.0.1')
# Keep ca.key off the cluster. With cert-manager, issue a Certificate for these names into
# a Secret (it holds the same three keys) and patch the two praxis-tls volumes to name it.
  - name: praxis-tls
    behavior: replace
    files:
      - tls.crt=tls.crt
      - tls.key=tls.key
      - ca.crt=ca.crt
