# S3 settings shared by the coordinator and the workers (credentials go in the
# btf-s3-credentials Secret: AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY).
apiVersion: v1
kind: ConfigMap
metadata:
  name: btf-s3
  namespace: btf
data:
  AWS_ENDPOINT_URL: https://s3.example.org
  AWS_REGION: us-east-1
  BTF_STATE: s3://btf-lab/state
