#!/usr/bin/env bash
# Installs what erpo needs to build and test on Debian 12, and nothing else.
# Idempotent: when every package is present it prints nothing and takes well under a second.
set -euo pipefail

# Why each package is here: the compiler and build tools; gRPC/Protobuf for the wire protocol;
# Abseil for Status and containers; Eigen (part of the project's dependency set; the tabular code
# uses no dense linear algebra yet); spdlog for logs;
# GoogleTest/GoogleMock for tests; Google Benchmark for the benchmarks; nlohmann-json for the
# JSON the CLI prints and reads (job files, policy files); SQLite for the coordinator's job store;
# openssl for the TLS tests, which make their certificates at test time; python3-matplotlib for
# experiments/plot_curves.py (learning-curve figures from erpo compare's results) and its test;
# clang-14 for tests/thread_safety, which checks the lock annotations GCC ignores (and for the
# libFuzzer build of tests/fuzz/run); zlib for reading numpy's compressed .npz tables; OpenSSL's libcrypto for the SHA-256 that names uploads; the
# python3 packages for the Python client (python/erpo: gRPC, protobuf, numpy, tqdm) and its
# pytest suite; kubernetes-client (kubectl) and python3-yaml for tests/deploy/k8s_manifest_test,
# which renders deploy/k8s with `kubectl kustomize` and reads the result (no cluster is needed;
# a kubectl already on PATH from elsewhere, such as the Google Cloud SDK's package, which owns
# /usr/bin/kubectl so that Debian's cannot be installed beside it, does as well);
# prometheus-cpp-dev for the coordinator's and workers' --metrics-listen (prometheus-cpp's core
# registry and its pull exposer, on civetweb; docs/METRICS.md); prometheus (the server and
# promtool) for tests/integration/metrics_test.cc, which runs a real one against a local
# cluster and lints /metrics with `promtool check metrics` (the test starts its own on a free
# port; where systemd runs, Debian's package also enables a prometheus.service on :9090, which
# nothing here needs); libcurl4-openssl-dev for that test's HTTP client; iproute2 for deploy/netns
# (network namespaces joined by veth pairs: the multi-host test bed); libcpp-httplib-dev for
# `erpo dashboard`'s HTTP server, and chromium, chromium-driver and python3-selenium for its
# tests in a headless browser.
PACKAGES=(
  g++ cmake ninja-build pkg-config
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libabsl-dev libeigen3-dev libspdlog-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libsqlite3-dev openssl
  python3-matplotlib clang-14 zlib1g-dev libssl-dev
  python3-grpcio python3-protobuf python3-numpy python3-pytest python3-tqdm
  kubernetes-client python3-yaml
  prometheus-cpp-dev prometheus libcurl4-openssl-dev
  iproute2 libcpp-httplib-dev chromium chromium-driver python3-selenium
)

missing=()
for p in "${PACKAGES[@]}"; do
  if [ "$p" = kubernetes-client ] && command -v kubectl >/dev/null 2>&1; then continue; fi
  # dpkg-query is fast and needs no package lists.
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "setup: installing ${missing[*]}" >&2
if [ "$(id -u)" -ne 0 ]; then
  echo "setup: these packages are missing and installing them needs root: ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done" >&2
