# A formation sweep as a Kubernetes Indexed Job: pod i runs shard i+1 of N
# (`--shard auto` reads JOB_COMPLETION_INDEX; `--shards` must equal `completions`).
# All pods write into one ReadWriteMany volume; files are written atomically and named per
# shard and process, so they never collide, and a restarted pod resumes (`--resume`). Two pods
# of one index alive at once (a node lost, not dead): the second is refused by the shard's lock
# in DIR (exit 2) and retried by the Job; the lock is released when the first process dies.
#
#   kubectl apply -f sweeps/cluster/k8s-indexed-job.yaml -l step=shards     # the shards
#   kubectl wait --for=condition=complete --timeout=24h job/formation-sweep
#   kubectl apply -f sweeps/cluster/k8s-indexed-job.yaml -l step=finalize   # then finalize
#
# Edit: the image (with `formation` on PATH), the sweep, N (completions, parallelism, --shards),
# the CPU request (= --jobs) and the volume claim.
apiVersion: batch/v1
kind: Job
metadata:
  name: formation-sweep
  labels: {app: formation, step: shards}
spec:
  completionMode: Indexed
  completions: 8          # N shards
  parallelism: 8
  backoffLimit: 16        # pod restarts resume where they stopped
  template:
    metadata:
      labels: {app: formation, step: shards}
    spec:
      restartPolicy: Never
      containers:
        - name: formation
          image: registry.example.org/formation:latest
          command: ["/bin/sh", "-c"]
          # Exit 1 means "rows written, some runs ended status != ok": the shard is done, the
          # failures are data; anything else (2 bad input, 130 interrupted, a crash) is retried.
          args:
            - >-
              formation sweep /sweeps/smoke.toml --out /data/smoke
              --shard auto --shards 8 --jobs 4 --resume;
              rc=$?; if [ "$rc" -eq 1 ]; then exit 0; fi; exit "$rc"
          resources:
            requests: {cpu: "4", memory: 1Gi}
            limits: {cpu: "4", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: sweeps, mountPath: /sweeps}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: formation-results}   # ReadWriteMany
        - name: sweeps
          configMap: {name: formation-sweeps}   # sweep files; the scenario path inside them is
                                                # relative to the sweep file, so ship both
---
# The finalize step: run once after every shard is done (it also runs fine when some failed).
# It checks that every planned run has a row, merges manifest-K-of-N.json into manifest.json
# and writes _SUCCESS.
apiVersion: batch/v1
kind: Job
metadata:
  name: formation-sweep-finalize
  labels: {app: formation, step: finalize}
spec:
  backoffLimit: 2
  template:
    metadata:
      labels: {app: formation, step: finalize}
    spec:
      restartPolicy: Never
      containers:
        - name: formation
          image: registry.example.org/formation:latest
          command: ["formation", "sweep", "/sweeps/smoke.toml", "--out", "/data/smoke", "--finalize"]
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: sweeps, mountPath: /sweeps}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: formation-results}
        - name: sweeps
          configMap: {name: formation-sweeps}
