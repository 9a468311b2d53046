apiVersion: apps/v1
kind: Deployment
metadata:
  name: btf-worker
  namespace: btf
  labels: {app: btf, component: worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app: btf, component: worker}
  template:
    metadata:
      labels: {app: btf, component: worker}
    spec:
      # SIGTERM: the worker finishes its tile, reports it and deregisters.
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: btf:local
          args: ["worker"]
          env:
            - {name: BTF_COORDINATOR, value: "btf-coordinator:50051"}
            - {name: BTF_TOKEN_FILE, value: /run/secrets/btf/token}
            - {name: BTF_WORKER_THREADS, value: "4"}
            - name: BTF_WORKER_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          envFrom:
            - configMapRef: {name: btf-s3}
            - secretRef: {name: btf-s3-credentials}
          volumeMounts:
            - {name: token, mountPath: /run/secrets/btf, readOnly: true}
          resources:
            requests: {cpu: "4", memory: 4Gi}
            limits: {memory: 8Gi}
          readinessProbe:
            exec:
              command: ["/usr/local/bin/btf", "health", "--coordinator", "btf-coordinator:50051"]
            periodSeconds: 10
          livenessProbe:
            exec:
              command: ["/usr/local/bin/btf", "health", "--coordinator", "btf-coordinator:50051"]
            periodSeconds: 30
            failureThreshold: 4
      volumes:
        - name: token
          secret: {secretName: btf-cluster-token}
