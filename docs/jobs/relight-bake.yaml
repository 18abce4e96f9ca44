# A sharded bake on Kubernetes (docs/scale.md): an Indexed Job of 4 pods, each baking shard
# $JOB_COMPLETION_INDEX/4 of /data/pipeline.toml into /data/parts/, then a Job that merges the
# parts into /data/scene.bundle. /data is a ReadWriteMany volume holding the pipeline file and
# the scene it names (kubectl cp, or whatever fills your volume).
#
#   kubectl apply -f docs/jobs/relight-bake.yaml        # the shards
#   kubectl wait --for=condition=complete job/relight-bake --timeout=2h
#   kubectl apply -f docs/jobs/relight-merge.yaml       # the merge
#
# Keep `completions`, `parallelism` and the /4 of --shard equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: relight-bake
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: relight:latest
          command: ["sh", "-c"]
          args:
            - >-
              cd /data && mkdir -p parts &&
              relight bake pipeline.toml --shard "$JOB_COMPLETION_INDEX/4"
              -o "parts/part-$JOB_COMPLETION_INDEX-of-4.bundle"
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: relight-data
