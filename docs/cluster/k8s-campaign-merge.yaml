# Merges the shards of k8s-campaign-job.yaml into OUT/merged (campaign.json, runs/).
apiVersion: batch/v1
kind: Job
metadata:
  name: ctwin-campaign-merge
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.invalid/ctwin:latest
          env:
            - { name: OUT, value: /results/cube-120g-campaign }
          command: ["/bin/sh", "-c"]
          args:
            - >-
              ctwin campaign merge --out "$OUT/merged" "$OUT"/shard-*
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: ctwin-results }
