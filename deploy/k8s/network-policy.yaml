# Who may reach the coordinator's gRPC port: the actor hosts, and pods labelled
# praxis-client=true (clients in the cluster; add your ingress's pods the same way). The
# kubelet's gRPC probes come from the node and are not subject to the policy. The actor
# hosts take no connections at all.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: praxis-coordinator
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: praxis-coordinator
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: praxis-actor-host
        - podSelector:
            matchLabels:
              praxis-client: "true"
      ports:
        - port: 50051
          protocol: TCP
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: praxis-actor-host
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: praxis-actor-host
  policyTypes: ["Ingress"]
  ingress: []
