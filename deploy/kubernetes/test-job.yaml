# A vlamotor test campaign on Kubernetes: a policy server (Deployment + Service), a shared
# volume for the pool and the runs, an Indexed Job with one shard per index, and a report
# Job that waits, suspended, until the campaign is done. See deploy/README.md.
#
#   kubectl apply -f deploy/kubernetes/test-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/vlamotor-test
#   kubectl patch job vlamotor-report --type=merge -p '{"spec":{"suspend":false}}'
#
# Replace before applying (marked REPLACE below): the two images, the policy server's
# command, the storage class. The test pods wait until the pool is on the volume at
# /data/pool (deploy/README.md shows how to copy it there) and the server answers.
---
# The shared volume: the pool (read) and the runs (written by every shard, one file per
# case, so the shards never write the same file). Pods of the Job may land on different
# nodes, hence ReadWriteMany.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: vlamotor-data
spec:
  accessModes: [ReadWriteMany]
  # REPLACE: a storage class of your cluster that offers ReadWriteMany (NFS, CephFS, EFS…).
  storageClassName: REPLACE-with-a-ReadWriteMany-storage-class
  resources:
    requests:
      storage: 20Gi
---
# The policy under test, as a plain network service: vlamotor only needs its address.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: policy-server
  labels:
    app: policy-server
spec:
  # More replicas share the load: each vlamotor worker keeps one connection.
  replicas: 1
  selector:
    matchLabels:
      app: policy-server
  template:
    metadata:
      labels:
        app: policy-server
    spec:
      containers:
        - name: server
          # REPLACE: an image that serves your policy with openpi's websocket server on port
          # 8000 (or OpenVLA's REST server: then use openvla+http://policy-server:8000/act
          # as the policy of the test Job).
          image: REPLACE-ME/openpi-policy-server:latest
          # REPLACE: how your image starts the server for your checkpoint, on port 8000.
          args: ["--port", "8000"]
          ports:
            - name: policy
              containerPort: 8000
          # Ready once it accepts connections (loading weights can take minutes).
          readinessProbe:
            tcpSocket:
              port: policy
            periodSeconds: 10
          resources:
            requests:
              nvidia.com/gpu: 1
            limits:
              nvidia.com/gpu: 1
---
apiVersion: v1
kind: Service
metadata:
  name: policy-server
spec:
  selector:
    app: policy-server
  ports:
    - name: policy
      port: 8000
      targetPort: policy
---
# The campaign: index i of the Job runs shard i+1 of N. Kubernetes gives each pod its index
# (JOB_COMPLETION_INDEX) but not the count, so the command says it: --shard-count 8 MUST
# equal completions (8). Change both together.
apiVersion: batch/v1
kind: Job
metadata:
  name: vlamotor-test
spec:
  completionMode: Indexed
  completions: 8       # N: the number of shards; equal to --shard-count below
  parallelism: 4       # P: shards running at once
  # A failed pod is retried, per index: finished cases are skipped, errored ones retried.
  backoffLimitPerIndex: 3
  podFailurePolicy:
    rules:
      # A pod evicted or preempted is not a failure of its shard.
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
  template:
    spec:
      restartPolicy: Never   # required by backoffLimitPerIndex
      initContainers:
        # Wait for the pool on the volume (copied in, then renamed into place: see
        # deploy/README.md) and for the policy server to accept connections: vlamotor
        # checks both at start, and a pod that fails for that spends a retry.
        - name: wait-for-pool-and-server
          image: busybox:1.36
          command:
            - sh
            - -c
            - |
              until [ -f /data/pool/index.json ]; do echo waiting for /data/pool; sleep 10; done
              until nc -z -w 2 policy-server 8000; do echo waiting for policy-server:8000; sleep 5; done
          volumeMounts:
            - name: data
              mountPath: /data
      containers:
        - name: vlamotor
          # REPLACE: an image with the vlamotor binary on PATH and a POSIX shell.
          image: REPLACE-ME/vlamotor:latest
          command:
            - sh
            - -c
            # vlamotor exits 1 when a case failed, errored or the run stopped; only errored
            # cases or a stop leave cases without a record, so only they fail the pod (and
            # it is retried). Failed cases are results: the report counts them.
            - |
              set -eu
              status=0
              summary=$(vlamotor test /data/pool --policy openpi://policy-server:8000 \
                -o /data/runs --shard auto --shard-count 8 --jobs 2 --format json) || status=$?
              printf '%s\n' "$summary"
              if [ "$status" = 1 ] \
                && printf '%s\n' "$summary" | grep -q '^  "errored": 0,$' \
                && printf '%s\n' "$summary" | grep -q '^  "stopped": null,$'; then
                echo "index $JOB_COMPLETION_INDEX done: each case of its shard has a record"
                exit 0
              fi
              exit "$status"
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
            claimName: vlamotor-data
---
# The report, created suspended: resume it once vlamotor-test is complete (see the top).
# It writes /data/runs/report.txt and /data/runs/report.json and fails when some case has
# no record.
apiVersion: batch/v1
kind: Job
metadata:
  name: vlamotor-report
spec:
  suspend: true
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: report
          # REPLACE: the same vlamotor image as above.
          image: REPLACE-ME/vlamotor:latest
          command:
            - sh
            - -c
            - |
              set -eu
              vlamotor report /data/runs > /data/runs/report.txt.part
              vlamotor report /data/runs --format json > /data/runs/report.json.part
              mv -f /data/runs/report.txt.part /data/runs/report.txt
              mv -f /data/runs/report.json.part /data/runs/report.json
              cat /data/runs/report.txt
              cases=$(sed -n 's/^  "cases": \([0-9]*\),$/\1/p' /data/runs/report.json)
              finished=$(sed -n 's/^  "done": \([0-9]*\),$/\1/p' /data/runs/report.json)
              if [ -z "$cases" ] || [ "$finished" != "$cases" ]; then
                echo "incomplete: $finished of $cases cases done; run vlamotor-test again" >&2
                exit 1
              fi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: vlamotor-data
