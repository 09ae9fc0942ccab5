# A ctwin campaign as a Kubernetes Indexed Job: completion index I of K runs shard I/K into a
# shared volume; a second Job (below) merges them. `completions` is the shard count (change it
# and the `/8` together); `parallelism` how many run at once. Build an image holding the ctwin
# binary, Mesa's lavapipe (Debian: mesa-vulkan-drivers) and the scenario files.
#
#   kubectl apply -f docs/cluster/k8s-campaign-job.yaml
#   kubectl wait --for=condition=complete job/ctwin-campaign --timeout=6h
#   kubectl apply -f docs/cluster/k8s-campaign-merge.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: ctwin-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: ctwin
          image: registry.example.invalid/ctwin:latest
          resources:
            requests: { cpu: "8", memory: 8Gi }
          env:
            - { name: SCENARIO, value: /opt/ctwin/scenarios/cube-120g-campaign.toml }
            - { name: RUNS, value: "200" }
            - { name: OUT, value: /results/cube-120g-campaign }
          command: ["/bin/sh", "-c"]
          # JOB_COMPLETION_INDEX is set by Kubernetes in every pod of an Indexed Job.
          args:
            - >-
              ctwin campaign --scenario "$SCENARIO" --runs "$RUNS" --jobs 8
              --shard "$JOB_COMPLETION_INDEX/8" --out "$OUT/shard-$JOB_COMPLETION_INDEX"
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: ctwin-results }
