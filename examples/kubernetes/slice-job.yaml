# A Trabecula print sharded over a Kubernetes Indexed Job: each pod slices its share of the
# layers (`--shard K/N`, K = the pod's completion index), writing to a shared volume; a
# second Job (or `kubectl exec` in any pod) then runs
#   slicer merge /work/shards/shard-* -o /work/part-slices --sl1 /work/part.sl1
# Set completions and parallelism to the shard count N, and N in the command below.
apiVersion: batch/v1
kind: Job
metadata:
  name: trabecula-slice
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
              slicer /work/part.obj --foam-modulus 0.02
              --shard "${JOB_COMPLETION_INDEX}/8" -q
              -o "/work/shards/shard-${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "8", memory: 8Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: trabecula-work }  # ReadWriteMany
