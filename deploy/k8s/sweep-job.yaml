# A trilimb sweep as a Kubernetes Indexed Job: pod i runs shard i of `completions`
# (trilimb reads JOB_COMPLETION_INDEX and, for the count, TRILIMB_SHARDS, which must equal
# `completions`). Each pod writes its result lines to the shared volume; afterwards
#   trilimb merge /results/shard-*.jsonl
# gives the report of the whole sweep. Build an image holding the repository with
# `cargo build --release` done (the binary at /trilimb/target/release/trilimb), and give the
# job a ReadWriteMany volume claim named trilimb-results.
apiVersion: batch/v1
kind: Job
metadata:
  name: trilimb-sweep
spec:
  completionMode: Indexed
  completions: 10
  parallelism: 10
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: trilimb:latest
          workingDir: /trilimb
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          env:
            - name: TRILIMB_SHARDS
              value: "10"
            - name: SCENARIO
              value: worlds/sweeps/reach_dynamic.toml
            - name: RUNS
              value: "200"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              target/release/trilimb sweep "$SCENARIO" --runs "$RUNS" --json --record none --threads 1
              > /results/shard-$JOB_COMPLETION_INDEX.jsonl.part;
              rc=$?; [ "$rc" -le 1 ] || exit "$rc";
              mv /results/shard-$JOB_COMPLETION_INDEX.jsonl.part /results/shard-$JOB_COMPLETION_INDEX.jsonl
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: trilimb-results
