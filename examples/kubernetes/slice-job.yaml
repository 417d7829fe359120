# A Trabecula print sharded over Kubernetes (docs/sharding.md): four Jobs on a shared
# ReadWriteMany volume, each started when the one before has completed:
#   kubectl apply -f slice-job.yaml -l step=shard
#   kubectl wait --for=condition=complete job/trabecula-shard --timeout=24h
#   kubectl apply -f slice-job.yaml -l step=decide  && kubectl wait ... job/trabecula-decide
#   kubectl apply -f slice-job.yaml -l step=finish  && kubectl wait ... job/trabecula-finish
#   kubectl apply -f slice-job.yaml -l step=merge
# The shard and finish Jobs are Indexed: pod K (JOB_COMPLETION_INDEX) takes shard K of N. Set
# completions and parallelism of both to the shard count N, and N in the shard command.
apiVersion: batch/v1
kind: Job
metadata:
  name: trabecula-shard
  labels: { step: shard }
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slicer
          # An image holding the `slicer` binary (cargo build --release -p slicer).
          image: registry.example/trabecula:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              mkdir -p /work/shards &&
              slicer /work/part.obj --foam-modulus 0.02 --sl1 part.sl1
              --shard "${JOB_COMPLETION_INDEX}/8" -q
              -o "/work/shards/raw-${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "8", memory: 8Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: trabecula-work }  # ReadWriteMany
---
apiVersion: batch/v1
kind: Job
metadata:
  name: trabecula-decide
  labels: { step: decide }
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slicer
          image: registry.example/trabecula:latest
          command: ["/bin/sh", "-c"]
          args:
            - slicer decide /work/shards/raw-* -q -o /work/shards/decisions.json
          resources:
            requests: { cpu: "1", memory: 2Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: trabecula-work }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: trabecula-finish
  labels: { step: finish }
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slicer
          image: registry.example/trabecula:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              slicer finish "/work/shards/raw-${JOB_COMPLETION_INDEX}"
              -d /work/shards/decisions.json -q
              -o "/work/shards/finished-${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "8", memory: 4Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: trabecula-work }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: trabecula-merge
  labels: { step: merge }
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slicer
          image: registry.example/trabecula:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              slicer merge /work/shards/finished-* -q
              -o /work/part-slices --sl1 /work/part.sl1
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: trabecula-work }
