# A drillprobe sweep as a Kubernetes Indexed Job: N pods, pod i runs shard i+1 of N
# (JOB_COMPLETION_INDEX counts from 0, `--shard K/N` from 1) into a shared volume; then
# merge-job.yaml joins the shards. The same contract as scripts/slurm (docs/scale.md):
# a failed index is retried alone (backoffLimitPerIndex), `drillprobe merge` refuses a set
# that misses a shard and names it.
#
#   kubectl apply -f scripts/kubernetes/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/drillprobe-sweep
#   kubectl apply -f scripts/kubernetes/merge-job.yaml
#
# Set the image (one with `drillprobe` on PATH and the repository's studies/ and data/ under
# /work/drillprobe), STUDY, N (= completions) and the claim of a ReadWriteMany volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: drillprobe-sweep
spec:
  completionMode: Indexed
  completions: 8          # N shards
  parallelism: 8
  backoffLimitPerIndex: 2 # a failed shard is retried alone (Kubernetes >= 1.29)
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/drillprobe:latest
          workingDir: /work/drillprobe
          env:
            - name: STUDY
              value: studies/several/two_contacts_monte_carlo.toml
            - name: N
              value: "8"
          command: ["/bin/sh", "-c"]
          # exec: the pod's stop signal (SIGTERM) reaches drillprobe, which marks its run
          # folder `interrupted`; `merge` leaves such a folder out when its retry finished
          args:
            - exec drillprobe run "$STUDY" --shard "$((JOB_COMPLETION_INDEX + 1))/$N" --out /runs/shards
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: drillprobe-runs
