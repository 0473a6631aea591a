# Statistical verification of a controller blob on Kubernetes: what scale/slurm/verify.sbatch
# does, as an Indexed Job (one pod per shard, index from JOB_COMPLETION_INDEX) and a merge Job
# that starts suspended and is released once every shard has succeeded.
#
#   kubectl apply -f scale/k8s/verify-job.yaml
#   kubectl wait --for=condition=complete job/tfstl-verify-shards --timeout=24h
#   kubectl patch job tfstl-verify-merge --type=merge -p '{"spec":{"suspend":false}}'
#   kubectl wait --for=condition=complete job/tfstl-verify-merge --timeout=2h
#   kubectl logs job/tfstl-verify-merge           # the table, with the violation bounds
#
# Resume after a failure (the shards Job ends Failed once an index has used up its retries):
# delete and re-apply the shards Job; pods of shards already marked done exit at once, so only
# the missing shards are computed again:
#
#   kubectl delete job tfstl-verify-shards && kubectl apply -f scale/k8s/verify-job.yaml
#
# What to edit before applying:
# * `image:` (both Jobs): an image with `tfstl` on PATH and the shipped weights/ in its working
#   directory; scale/k8s/Dockerfile builds one (see scale/README.md). `tfstl:latest` with
#   imagePullPolicy IfNotPresent suits a local cluster (kind load / minikube image load).
# * the ConfigMap below (blob, trials, strategies, seed, shard count), and `completions` of
#   the shards Job, which must equal SHARDS; `parallelism` is how many pods run at once.
# * the volume holding DIR (/data/$RUN): the PersistentVolumeClaim below asks for
#   ReadWriteMany storage, since shard pods on different nodes write to it at once (NFS,
#   CephFS, a cloud file store: set storageClassName to such a class). On a single-node
#   cluster ReadWriteOnce works too. Without a storage class, replace the claim in both Jobs by
#   a hostPath volume on a folder that is the same shared mount on every node, e.g.
#       volumes: [{name: data, hostPath: {path: /mnt/shared/tfstl, type: DirectoryOrCreate}}]
#
# Output on the volume, in /data/$RUN: shards/ (one JSON-lines file of per-trial records per
# shard, from `tfstl simulate --shard I/SHARDS --out`), done/I (shard I finished), and from
# the merge Job merged.txt and merged.json (`tfstl merge`). Copy them out through any pod that
# mounts the claim, e.g.
#   kubectl run tfstl-results --image=busybox --restart=Never --overrides='{"spec":{"volumes":
#     [{"name":"data","persistentVolumeClaim":{"claimName":"tfstl-verify-data"}}],"containers":
#     [{"name":"c","image":"busybox","command":["sleep","3600"],
#       "volumeMounts":[{"name":"data","mountPath":"/data"}]}]}}'
#   kubectl cp tfstl-results:/data/verify-h32/merged.json merged.json
#
# backoffLimitPerIndex needs Kubernetes 1.29 or later (beta there, on by default; GA in 1.33);
# on older clusters remove it and maxFailedIndexes and rely on backoffLimit.
apiVersion: v1
kind: ConfigMap
metadata:
  name: tfstl-verify
data:
  RUN: verify-h32              # folder on the volume: /data/$RUN
  WEIGHTS: weights/coverage-h32.tfw   # relative to the image's working directory, or absolute
  TASK: coverage
  TRIALS: "1000000"
  STRATEGIES: tf,tfstar3
  SEED: "0"
  SHARDS: "64"                 # = completions of tfstl-verify-shards
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tfstl-verify-data
spec:
  accessModes: [ReadWriteMany]
  # storageClassName: nfs-client
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: tfstl-verify-shards
spec:
  completionMode: Indexed
  completions: 64              # = SHARDS in the ConfigMap
  parallelism: 64
  backoffLimitPerIndex: 2      # each shard is retried twice
  maxFailedIndexes: 8          # give up early when many shards fail
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: tfstl:latest
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: tfstl-verify
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              i=$JOB_COMPLETION_INDEX
              d=/data/$RUN
              [ "$i" -lt "$SHARDS" ] || { echo "index $i >= SHARDS $SHARDS: completions and SHARDS differ" >&2; exit 2; }
              mkdir -p "$d/shards" "$d/done"
              if [ -e "$d/done/$i" ]; then echo "shard $i/$SHARDS already done"; exit 0; fi
              echo "shard $i/$SHARDS on $(hostname): $TRIALS trials of $WEIGHTS, seed $SEED, $STRATEGIES"
              start=$(date +%s)
              tfstl simulate --weights "$WEIGHTS" --task "$TASK" --trials "$TRIALS" --seed "$SEED" \
                --strategies "$STRATEGIES" --threads 1 --shard "$i/$SHARDS" --out "$d/shards"
              echo "pod $(hostname) seconds $(( $(date +%s) - start ))" > "$d/done/$i.tmp"
              mv "$d/done/$i.tmp" "$d/done/$i"
          resources:
            # One core per shard, requests = limits (Guaranteed QoS), so the step timings
            # come from a core of its own.
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: tfstl-verify-data
---
apiVersion: batch/v1
kind: Job
metadata:
  name: tfstl-verify-merge
spec:
  suspend: true                # released by `kubectl patch ... suspend:false` (see the top)
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: tfstl:latest
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: tfstl-verify
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              d=/data/$RUN
              missing=""
              i=0
              while [ "$i" -lt "$SHARDS" ]; do
                [ -e "$d/done/$i" ] || missing="$missing $i"
                i=$((i + 1))
              done
              [ -z "$missing" ] || { echo "shards not done:$missing (re-apply the shards Job)" >&2; exit 2; }
              tfstl merge "$d/shards" > "$d/merged.txt.tmp"
              tfstl merge "$d/shards" --json > "$d/merged.json.tmp"
              mv "$d/merged.json.tmp" "$d/merged.json"
              mv "$d/merged.txt.tmp" "$d/merged.txt"
              cat "$d/merged.txt"
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: tfstl-verify-data
