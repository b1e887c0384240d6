"""The one exception every failed call to the coordinator raises."""

from typing import Optional

import grpc


class ErpoError(Exception):
    """A call to the coordinator failed.

    `code` is the grpc.StatusCode and `message` the coordinator's own text (for
    INVALID_ARGUMENT it names the field and what is allowed, docs/SERVICE.md "Bad input").
    """

    def __init__(self, code: grpc.StatusCode, message: str, address: Optional[str] = None):
        self.code = code
        self.message = message
        self.address = address
        super().__init__(code, message)

    def __str__(self) -> str:
        if self.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED) and self.address:
            # The same hint as the CLI: gRPC's own text rarely says what to do.
            return (f"{self.code.name}: cannot reach the coordinator at {self.address} (is it running? "
                    f"deploy/local starts one; Client(address) or ERPO_COORDINATOR names another): "
                    f"{self.message}")
        return f"{self.code.name}: {self.message}"

    @classmethod
    def from_rpc(cls, error: grpc.RpcError, address: Optional[str] = None) -> "ErpoError":
        return cls(error.code(), error.details() or "", address)
