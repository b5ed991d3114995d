# One coseg job as a Kubernetes Indexed Job: every pod is one timely process.
#
# Process index = JOB_COMPLETION_INDEX (set by Kubernetes for Indexed Jobs), processes =
# completions. With a headless Service named like the Job, pod i is reachable as
# <job>-<i>.<service>, so every pod writes the same hostfile before it starts. Resubmitting
# the Job after a failure resumes it: every stage's output under --out is keyed and reused.
apiVersion: v1
kind: Service
metadata:
  name: coseg-demo
spec:
  clusterIP: None            # headless: DNS names for the pods, no load balancing
  selector:
    job-name: coseg-demo
  ports:
    - port: 4100
---
apiVersion: batch/v1
kind: Job
metadata:
  name: coseg-demo
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4             # all processes must run at once: timely connects them all
  backoffLimit: 0            # one failed pod fails the whole timely cluster; resubmit instead
  template:
    spec:
      subdomain: coseg-demo  # pod hostnames <job>-<index>.coseg-demo
      restartPolicy: Never
      volumes:
        - name: shared
          persistentVolumeClaim: { claimName: coseg-shared }   # ReadWriteMany
      containers:
        - name: coseg
          image: registry.example.com/coseg:latest
          resources:
            requests: { cpu: "2", memory: 8Gi }
          env:
            - name: PROCESSES
              value: "4"
          volumeMounts:
            - { name: shared, mountPath: /shared }   # one output location for all pods
          command: ["/bin/bash", "-c"]
          args:
            - |
              set -euo pipefail
              for i in $(seq 0 $((PROCESSES - 1))); do echo "coseg-demo-$i.coseg-demo:4100"; done > /tmp/hostfile
              exec coseg run pipelines/demo.toml --out /shared/out/demo \
                --threads 2 --processes "$PROCESSES" --process "$JOB_COMPLETION_INDEX" \
                --hostfile /tmp/hostfile --connect-timeout 600
