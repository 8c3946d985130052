# Actor hosts: each pod runs `praxis host`, which starts one actor per core of its own
# (--actors auto) over iceoryx2 in the pod's /dev/shm and relays their segments to the
# coordinator, and each epoch's weights back, over one gRPC stream.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: praxis-actor-host
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: praxis-actor-host
  template:
    metadata:
      labels:
        app.kubernetes.io/name: praxis-actor-host
    spec:
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # One host per node: the actors of a host use every core it has.
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: praxis-actor-host
      terminationGracePeriodSeconds: 15
      containers:
        - name: host
          image: praxis
          imagePullPolicy: IfNotPresent
          args:
            - host
            - --coordinator
            - https://praxis-coordinator-0.praxis-coordinator:50051
            # The CA the coordinator's certificate is verified against.
            - --tls-ca
            - /etc/praxis/tls/ca.crt
            - --actors
            - auto
            - --name
            - $(POD_NAME)
            - --work-dir
            - /tmp/praxis-host
          env:
            - name: RUST_LOG
              value: info
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # The fleet's host credential: it can join runs and nothing else.
            - name: PRAXIS_TOKEN
              valueFrom:
                secretKeyRef:
                  name: praxis-token
                  key: host-token
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
              ephemeral-storage: 1Gi
            limits:
              cpu: "64"
              memory: 8Gi
              ephemeral-storage: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: dshm
              mountPath: /dev/shm
            - name: tmp
              mountPath: /tmp
            - name: tls-ca
              mountPath: /etc/praxis/tls
              readOnly: true
      volumes:
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 1Gi
        - name: tmp
          emptyDir: {}
        # Only the CA of the coordinator's TLS Secret: a host never holds its key.
        - name: tls-ca
          secret:
            secretName: praxis-tls
            defaultMode: 0440
            items:
              - key: ca.crt
                path: ca.crt
