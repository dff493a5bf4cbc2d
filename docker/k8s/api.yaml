# The API as a single replica over a persistent volume: the queue is one SQLite file, so never
# two pods at once (strategy Recreate, ReadWriteOnce). Workers: workers.yaml.
#   kubectl create secret generic overtop-tokens \
#     --from-literal=tokens='lab:submit:…,workers:work:…,ops:admin:…'
#   kubectl apply -f docker/k8s/api.yaml -f docker/k8s/workers.yaml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: overtop-data
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests: { storage: 10Gi }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: overtop-api
spec:
  replicas: 1
  strategy: { type: Recreate }
  selector: { matchLabels: { app: overtop-api } }
  template:
    metadata: { labels: { app: overtop-api } }
    spec:
      terminationGracePeriodSeconds: 30   # SIGTERM: finish requests, checkpoint the WAL
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001 }
      containers:
        - name: api
          image: overtop:latest
          args: ["serve", "--config", "/etc/overtop/overtop.toml", "--bind", "0.0.0.0:8080",
                 "--database", "/data/overtop.db", "--slots", "0", "--log-format", "json"]
          env:
            - name: OVERTOP_TOKENS
              valueFrom: { secretKeyRef: { name: overtop-tokens, key: tokens } }
          ports: [{ containerPort: 8080, name: http }]
          readinessProbe:
            httpGet: { path: /readyz, port: http }
            periodSeconds: 10
          livenessProbe:
            httpGet: { path: /healthz, port: http }
            periodSeconds: 20
            failureThreshold: 3
          volumeMounts: [{ name: data, mountPath: /data }]
          resources:
            requests: { cpu: "1", memory: 256Mi }
            limits: { memory: 1Gi }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: overtop-data }
---
apiVersion: v1
kind: Service
metadata:
  name: overtop-api
spec:
  selector: { app: overtop-api }
  ports: [{ port: 8080, targetPort: http, name: http }]
