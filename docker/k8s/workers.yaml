# Workers as a Kubernetes Deployment, scaled at will (the API, api.yaml, stays a single replica
# while the queue is SQLite). The token is the work-role one of the API's secret.
#   kubectl create secret generic overtop-worker --from-literal=token=…
apiVersion: apps/v1
kind: Deployment
metadata:
  name: overtop-worker
spec:
  replicas: 4
  selector: { matchLabels: { app: overtop-worker } }
  template:
    metadata: { labels: { app: overtop-worker } }
    spec:
      terminationGracePeriodSeconds: 30   # SIGTERM: running jobs are handed back
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001 }
      containers:
        - name: worker
          image: overtop:latest
          args: ["worker", "--server", "http://overtop-api:8080", "--slots", "1", "--threads-per-slot", "2",
                 "--log-format", "json"]
          env:
            - name: OVERTOP_WORKER_TOKEN
              valueFrom: { secretKeyRef: { name: overtop-worker, key: token } }
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
            - name: POD_NAMESPACE
              valueFrom: { fieldRef: { fieldPath: metadata.namespace } }
          resources:
            requests: { cpu: "2", memory: 512Mi }
            limits: { cpu: "2", memory: 2Gi }
