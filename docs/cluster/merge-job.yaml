# Merges the shards of montecarlo-job.yaml (apply it once that Job has completed).
apiVersion: batch/v1
kind: Job
metadata:
  name: ccoguide-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.com/ccoguide:latest
          command: ["sh", "-c", "exec ccoguide montecarlo merge /shared/suite/shard-*-of-8 --out /shared/suite/merged"]
          volumeMounts:
            - {name: shared, mountPath: /shared}
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: ccoguide-shared
