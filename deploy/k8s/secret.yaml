# The shared cluster token. Create it from a file rather than committing one:
#   kubectl -n btf create secret generic btf-cluster-token --from-file=token=./cluster-token
apiVersion: v1
kind: Secret
metadata:
  name: btf-cluster-token
  namespace: btf
type: Opaque
stringData:
  token: REPLACE-WITH-A-RANDOM-TOKEN-OF-32-CHARACTERS
