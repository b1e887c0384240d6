# deploy/k8s and deploy/Containerfile against this build's binaries (no cluster, no containers):
# renders every kustomization with `kubectl kustomize` (deploy/setup.sh installs Debian's
# kubernetes-client; without a kubectl the test fails saying so), checks the objects, that
# every flag a container passes is in its binary's --help and the probe ports are the listen
# port, then runs the rendered command lines (docs/KUBERNETES.md, "What has been run").
# /usr/bin/python3 first: Debian's python3-yaml and python3-grpcio live in its dist-packages.
find_program(ERPO_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(ERPO_PYTHON3 python3)
add_test(NAME Deploy.K8sManifests
         COMMAND ${ERPO_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/k8s_manifest_test
                 ${PROJECT_SOURCE_DIR}/deploy/k8s $<TARGET_FILE:erpo-coordinator> $<TARGET_FILE:erpo-worker>)
set_tests_properties(Deploy.K8sManifests PROPERTIES LABELS deploy TIMEOUT 60)
