"""The coordinator's grpc.health.v1 service, as a load balancer or the kubelet asks it: SERVING
for the server ("") and for each API by name, NOT_FOUND for other names, and NOT_SERVING for
all once a SIGTERM starts the drain."""

import grpc

SERVING, NOT_SERVING = 1, 2


def encode(service: str) -> bytes:
    """HealthCheckRequest by hand (no generated health stubs needed): field 1, a string."""
    name = service.encode()
    return b"\x0a" + bytes([len(name)]) + name if name else b""


def status_of(response: bytes) -> int:
    """HealthCheckResponse: field 1, the status enum (UNKNOWN, its default, is sent as nothing)."""
    if not response:
        return 0
    assert response[0] == 0x08, response
    return response[1]


def check(channel, service: str) -> int:
    call = channel.unary_unary("/grpc.health.v1.Health/Check", request_serializer=lambda r: r,
                               response_deserializer=lambda r: r)
    return status_of(call(encode(service), timeout=5))


def test_health_names_both_apis_and_turns_not_serving_on_drain(tmp_path, launcher):
    process, address = launcher.coordinator(tmp_path)
    channel = grpc.insecure_channel(address)
    for service in ("", "erpo.v1.ErpoService", "erpo.v1.WorkerService"):
        assert check(channel, service) == SERVING, service
    try:
        check(channel, "erpo.v1.NoSuchService")
        raise AssertionError("an unknown service name was answered")
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.NOT_FOUND

    # Watch, as a load balancer's health checking does: the status now, then each change.
    streams = {}
    for service in ("", "erpo.v1.ErpoService", "erpo.v1.WorkerService"):
        watch = channel.unary_stream("/grpc.health.v1.Health/Watch", request_serializer=lambda r: r,
                                     response_deserializer=lambda r: r)
        streams[service] = watch(encode(service), timeout=20)
        assert status_of(next(streams[service])) == SERVING, service
    process.terminate()  # the drain: the health service turns NOT_SERVING before the port closes
    for service, stream in streams.items():
        seen = []
        try:
            for response in stream:
                seen.append(status_of(response))
                if seen[-1] == NOT_SERVING:
                    stream.cancel()  # the drain need not wait for this stream
                    break
        except grpc.RpcError:
            pass  # the server went away after saying so
        assert NOT_SERVING in seen, (service, seen)
    assert process.wait(timeout=10) == 0
    channel.close()
