# The merge after docs/jobs/relight-bake.yaml has completed: every part of /data/parts/ into
# /data/scene.bundle (the bundle one process would have baked, byte for byte).
apiVersion: batch/v1
kind: Job
metadata:
  name: relight-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: relight:latest
          command: ["sh", "-c"]
          args:
            - >-
              cd /data &&
              relight bake merge parts/part-*-of-4.bundle -o scene.bundle
          resources:
            requests:
              cpu: "1"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: relight-data
