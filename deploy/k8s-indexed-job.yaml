# A flight archive as a Kubernetes Indexed Job: 8 shards of one flight, one pod each.
# Each pod fuses its contiguous 1/8 of the pairs (`--shard auto/8` reads JOB_COMPLETION_INDEX)
# into its own run database; a final step joins them:
#   irfuse db merge /data/out/run.sqlite /data/out/shard-*.sqlite
# The image is any Debian image with irfuse on the PATH (ffmpeg for video inputs; a Vulkan
# driver for --backend gpu). /data is a volume holding the flight and the outputs.
apiVersion: batch/v1
kind: Job
metadata:
  name: irfuse-flight-t07
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16          # a killed pod is simply rerun: the batch resumes where it stopped
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: irfuse
          image: registry.example.org/irfuse:0.1
          command: ["/bin/sh", "-c"]
          args:
            - >-
              irfuse batch
              --thermal /data/flight/thermal --rgb /data/flight/rgb
              --thermal-times /data/flight/thermal.csv --rgb-times /data/flight/rgb.csv
              --out /data/out --db /data/out/shard-${JOB_COMPLETION_INDEX}.sqlite
              --shard auto/8 --no-html --jobs 4;
              rc=$?; [ $rc -le 1 ] && exit 0 || exit $rc
          # exit 1 means "some pairs failed" (recorded in the database), not a crash
          resources:
            requests: { cpu: "4", memory: 4Gi }
            limits: { memory: 8Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: inspection-flights }
