# A Monte Carlo sharded over a Kubernetes Indexed Job: pod K of N flies the runs i with
# i mod N = K of every scenario and mode (ccoguide reads K from JOB_COMPLETION_INDEX, which an
# Indexed Job sets) into /shared/suite/shard-K-of-N on a ReadWriteMany volume; the second Job
# merges them once the first has completed:
#
#   kubectl apply -f docs/cluster/montecarlo-job.yaml            # the shards
#   kubectl wait --for=condition=complete --timeout=2h job/ccoguide-montecarlo
#   kubectl apply -f docs/cluster/merge-job.yaml                 # the merge
#   # the merged table.json, table.md, runs.csv and figures are in /shared/suite/merged
#
# The image only needs the ccoguide binary (e.g. FROM debian:bookworm-slim, COPY
# target/release/ccoguide /usr/local/bin/); every pod must run the same image, since the
# merge refuses shards of another build. Keep `--shards` equal to `completions`.
apiVersion: batch/v1
kind: Job
metadata:
  name: ccoguide-montecarlo
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: montecarlo
          image: registry.example.com/ccoguide:latest
          command:
            - ccoguide
            - montecarlo
            - --suite
            - --runs=100
            - --shards=8
            - --threads=2
            - --out=/shared/suite
          resources:
            requests: {cpu: "2", memory: 512Mi}
            limits: {memory: 1Gi}
          volumeMounts:
            - {name: shared, mountPath: /shared}
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: ccoguide-shared   # ReadWriteMany (NFS, CephFS, EFS, Filestore, …)
