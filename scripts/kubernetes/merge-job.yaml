# Joins the shards of scripts/kubernetes/sweep-job.yaml into one run folder under /runs (the
# tables a single-machine run gives). Fails, naming the missing shards as K/N, when the set is
# incomplete: rerun those indexes (a Job of completions N with only them, or the sweep job
# with `backoffLimitPerIndex` raised), then apply this job again.
apiVersion: batch/v1
kind: Job
metadata:
  name: drillprobe-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/drillprobe:latest
          command: ["/bin/sh", "-c"]
          args:
            - exec drillprobe merge /runs/shards/*/*/ --out /runs
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: drillprobe-runs
