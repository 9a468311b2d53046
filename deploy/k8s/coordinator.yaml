apiVersion: v1
kind: Namespace
metadata:
  name: btf
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: btf-coordinator
  namespace: btf
  labels: {app: btf, component: coordinator}
spec:
  # One coordinator: job state lives in object storage (BTF_STATE), so a
  # replacement pod resumes every unfinished job.
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app: btf, component: coordinator}
  template:
    metadata:
      labels: {app: btf, component: coordinator}
    spec:
      containers:
        - name: coordinator
          image: btf:local
          args: ["coordinator"]
          ports:
            - {name: grpc, containerPort: 50051}
          env:
            - {name: BTF_LISTEN, value: "0.0.0.0:50051"}
            # In-cluster traffic only (a ClusterIP service); use --tls-cert/--tls-key across networks.
            - {name: BTF_ALLOW_PLAINTEXT_NETWORK, value: "true"}
            - {name: BTF_TOKEN_FILE, value: /run/secrets/btf/token}
          envFrom:
            - configMapRef: {name: btf-s3}
            - secretRef: {name: btf-s3-credentials}
          volumeMounts:
            - {name: token, mountPath: /run/secrets/btf, readOnly: true}
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {memory: 8Gi}
          readinessProbe:
            exec:
              command: ["/usr/local/bin/btf", "health", "--coordinator", "127.0.0.1:50051"]
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["/usr/local/bin/btf", "health", "--coordinator", "127.0.0.1:50051"]
            periodSeconds: 10
            failureThreshold: 6
      volumes:
        - name: token
          secret: {secretName: btf-cluster-token}
---
apiVersion: v1
kind: Service
metadata:
  name: btf-coordinator
  namespace: btf
spec:
  selector: {app: btf, component: coordinator}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
