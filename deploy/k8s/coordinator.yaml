# The coordinator and the learner it spawns (and its own local actors): one replica, one
# volume for the runs and the demonstration/skill cache, /dev/shm in memory for iceoryx2.
apiVersion: v1
kind: Service
metadata:
  name: praxis-coordinator
spec:
  # Headless: the StatefulSet's pod gets the stable name
  # praxis-coordinator-0.praxis-coordinator.<namespace>.svc, which the actor hosts dial.
  clusterIP: None
  selector:
    app.kubernetes.io/name: praxis-coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: praxis-coordinator
spec:
  serviceName: praxis-coordinator
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: praxis-coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: praxis-coordinator
    spec:
      # The coordinator calls no Kubernetes API: no service-account token in the pod.
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # SIGTERM stops every run cleanly (learner, actors, shared memory) first.
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: praxis
          imagePullPolicy: IfNotPresent
          args:
            - serve
            - --bind
            - 0.0.0.0:50051
            - --runs-root
            - /var/lib/praxis/runs
            - --token-file
            - /etc/praxis/token/token
            - --require-token
            - --host-credentials
            - /etc/praxis/token/hosts
            # TLS on the gRPC port (tokens and frames never cross the network in clear);
            # the kubelet's grpc probes speak no TLS, so health alone is also served in
            # plaintext on its own port (it tells only SERVING or NOT_SERVING).
            - --tls-cert
            - /etc/praxis/tls/tls.crt
            - --tls-key
            - /etc/praxis/tls/tls.key
            - --health-bind
            - 0.0.0.0:50052
            # Runs are admitted by their estimated footprints: shared memory within three
            # quarters of the 2Gi /dev/shm below (memory: of the pod's limit, by default).
            - --max-shm-mb
            - "1536"
          workingDir: /var/lib/praxis
          env:
            - name: RUST_LOG
              value: info
            # For `kubectl exec ... praxis train --server https://127.0.0.1:50051` (the
            # certificate names 127.0.0.1; see deploy/k8s-overlay-example).
            - name: PRAXIS_TLS_CA
              value: /etc/praxis/tls/ca.crt
            - name: PRAXIS_TOKEN
              valueFrom:
                secretKeyRef:
                  name: praxis-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: health
              containerPort: 50052
              protocol: TCP
          # grpc.health.v1.Health answers without the bearer token (it tells only SERVING).
          startupProbe:
            grpc:
              port: 50052
              service: praxis.v1.Control
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50052
              service: praxis.v1.Control
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50052
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 4Gi
              ephemeral-storage: 1Gi
            limits:
              cpu: "16"
              memory: 16Gi
              ephemeral-storage: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: runs
              mountPath: /var/lib/praxis
            - name: dshm
              mountPath: /dev/shm
            - name: tmp
              mountPath: /tmp
            - name: token
              mountPath: /etc/praxis/token
              readOnly: true
            - name: tls
              mountPath: /etc/praxis/tls
              readOnly: true
            - name: spec
              mountPath: /etc/praxis/spec
              readOnly: true
      volumes:
        # iceoryx2's data segments (the learner and its local actors share them).
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
        # iceoryx2's node and service files (/tmp/praxis-iceoryx2-<uid>).
        - name: tmp
          emptyDir: {}
        - name: token
          secret:
            secretName: praxis-token
            defaultMode: 0440
        - name: tls
          secret:
            secretName: praxis-tls
            defaultMode: 0440
        - name: spec
          configMap:
            name: praxis-spec
  volumeClaimTemplates:
    - metadata:
        name: runs
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 50Gi
